"""Seed 001's odor room: wind field, plume (exact one-step update vs substeps), env API, rules, baselines, CLI, render."""

from __future__ import annotations

import json

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from scipy import stats
from stable_baselines3 import PPO

import envs
from envs.odor_source import OdorSourceConfig, OdorSourceCore, OdorSourceEnv
from envs.odor_source.plume import PuffPlume
from envs.odor_source.plume_config import TURBULENCE, PlumeConfig
from envs.odor_source.scenario import STANDARD_OBSTACLES
from envs.odor_source.wind import MeanWindField
from sb3_marl import make_vec_env
from sb3_marl.cli.evaluate import main as evaluate_main
from sb3_marl.evaluation import evaluate_episodes, random_policy, reference_policy

ODOR_IDS = sorted(envs.ODOR_SOURCE_SCENARIOS)


# ------------------------------------------------------------------------------------------------------- wind, plume
def test_potential_flow_conserves_the_inlet_flux_and_stops_at_obstacles() -> None:
    field = MeanWindField(STANDARD_OBSTACLES)
    ys = np.linspace(-3, 3, 601)
    for x in (0.5, 3.4, 5.0, 6.9, 9.5):  # the flux through every cross-section is U * width
        flux = np.trapezoid(field(np.stack([np.full_like(ys, x), ys], axis=1))[:, 0], ys)
        assert flux == pytest.approx(6.0, rel=1e-3)
    assert np.allclose(field(np.array([[3.4, -1.2], [4.9, 1.0]])), 0.0)  # inside obstacles
    assert field(np.array([[3.4, -0.5]]))[0, 0] > 1.2  # faster past the obstacle's top
    np.testing.assert_allclose(MeanWindField()(np.array([[2.0, 1.0]])), [[1.0, 0.0]])  # no obstacle: uniform


def _detections(exact: bool, n: int, seed: int) -> np.ndarray:
    """Detections ``C >= 1`` on cross-wind lines at x = 4 and 8 m, one sample per copy after warm-up and 3 decisions."""
    ys = np.linspace(-2.5, 2.5, 11)
    line = np.concatenate([np.stack([np.full_like(ys, x), ys], axis=1) for x in (4.0, 8.0)])
    plume = PuffPlume(PlumeConfig(exact=exact), n)
    rngs = [np.random.default_rng(seed + k) for k in range(n)]
    plume.set_condition(np.arange(n), np.full(n, 0.5), [TURBULENCE["high"]] * n, np.zeros(n, dtype=bool))
    sources = np.tile([1.0, 0.0], (n, 1))
    if exact:
        plume.reset(np.arange(n), sources, rngs)
    else:
        plume.warm_up_substeps(np.arange(n), sources, rngs)
    for _ in range(3):
        plume.advance(rngs) if exact else plume.advance_substeps(rngs)
    assert (plume.count < plume.config.max_puffs).all()
    return plume.concentration(np.broadcast_to(line, (n, len(line), 2)).copy()) >= 1.0


def test_solid_cell_lookup_equals_the_box_test_on_the_standard_layout() -> None:
    from envs.odor_source.plume import inside_boxes

    field = MeanWindField(STANDARD_OBSTACLES)
    boxes = np.array(STANDARD_OBSTACLES)
    assert field.aligned_with(boxes)
    assert not field.aligned_with(boxes + 0.05)
    points = np.random.default_rng(0).uniform([-0.5, -3.5], [10.5, 3.5], size=(20000, 2))
    expected = inside_boxes(points, boxes)
    assert expected.sum() > 300  # the sample really hits the obstacles
    np.testing.assert_array_equal(field.in_solid(points), expected)


def test_exact_update_reproduces_the_substepped_detection_statistics() -> None:
    """Closed-form warm-up + one-step updates vs 0.05 s substeps (high turbulence, where they differ most)."""
    exact, substeps = _detections(True, 200, 0), _detections(False, 200, 10**6)
    print("detection rate exact", exact.mean(axis=0).round(2), "substeps", substeps.mean(axis=0).round(2))
    assert np.abs(exact.mean(axis=0) - substeps.mean(axis=0)).max() < 0.15  # per probe
    assert abs(exact.mean() - substeps.mean()) < 0.04  # overall
    assert stats.mannwhitneyu(exact.sum(axis=1), substeps.sum(axis=1)).pvalue > 0.001  # probes hit per copy


def test_medium_centreline_detection_lies_in_the_spec_band() -> None:
    """SPEC 4 item 4: P(C >= 1) at x = 4 m, y = 0 (3 m downwind of a source at x = 1), medium turbulence, in [0.4, 0.9]."""
    n = 100
    plume = PuffPlume(PlumeConfig(), n)
    rngs = [np.random.default_rng(k) for k in range(n)]
    plume.set_condition(np.arange(n), np.full(n, 0.5), [TURBULENCE["medium"]] * n, np.zeros(n, dtype=bool))
    plume.reset(np.arange(n), np.tile([1.0, 0.0], (n, 1)), rngs)
    hits = []
    for _ in range(10):
        plume.advance(rngs)
        hits.append(plume.concentration(np.tile([[[4.0, 0.0]]], (n, 1, 1)))[:, 0] >= 1.0)
    print("P(C >= 1) at (4, 0), medium:", np.mean(hits))
    assert 0.4 <= np.mean(hits) <= 0.9


# ------------------------------------------------------------------------------------------------------------- env
@pytest.mark.parametrize(
    "kwargs", [{}, {"obstacles": "standard", "n_robots": 2}, {"mixed": True, "observation": "egocentric"}]
)
def test_pettingzoo_api_and_seeding(kwargs: dict) -> None:
    parallel_api_test(OdorSourceEnv(max_cycles=20, warmup=5.0, **kwargs), num_cycles=60)
    parallel_seed_test(lambda: OdorSourceEnv(max_cycles=20, warmup=5.0, **kwargs))


@pytest.mark.parametrize("env_id", ODOR_IDS)
def test_ids_build_with_27_observations(env_id: str) -> None:
    env = pettingzoo.make("parallel", env_id, warmup=2.0)
    obs, infos = env.reset(seed=0)
    assert obs["robot_0"].shape == (27,) and env.action_space("robot_0").n == 8
    assert env.observation_space("robot_0").contains(obs["robot_0"])
    assert {"wind", "detected", "distance", "LB", "heading"} <= set(infos["robot_0"])


def test_egocentric_observation_is_odometry_from_the_start() -> None:
    env = OdorSourceEnv(observation="egocentric", warmup=2.0)
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs["robot_0"][0:2], 0.0)
    start = env.core.pos[0, 0].copy()
    obs, *_ = env.step({"robot_0": 2})  # +y, 0.25 m
    moved = env.core.pos[0, 0] - start
    np.testing.assert_allclose(obs["robot_0"][0:2], [moved[0] / 5, moved[1] / 3], atol=1e-6)


def _core(**kwargs: object) -> OdorSourceCore:
    core = OdorSourceCore(OdorSourceConfig(warmup=2.0, **kwargs), 1)  # type: ignore[arg-type]
    core.reset(np.array([0]), [np.random.default_rng(0)])
    return core


def test_success_within_the_found_radius() -> None:
    core = _core()
    core.pos[0, 0] = core.source[0] + [0.7, 0.0]
    core.distance[0, 0] = 0.7
    rewards, terminated, truncated = core.step(np.array([[4]]))  # -x: 0.45 m from the source
    assert terminated[0] and not truncated[0]
    assert rewards[0, 0] == pytest.approx(-0.05 + 1.0 + 10.0)
    metrics = core.metrics(np.array([0]))[0]
    assert metrics["success"] == 1.0 and metrics["steps"] == 1
    core.reset(np.array([0]), [np.random.default_rng(1)])
    core.pos[0, 0] = core.source[0] + [0.8, 0.0]
    core.distance[0, 0] = 0.8
    _, terminated, _ = core.step(np.array([[4]]))  # 0.55 m: not yet
    assert not terminated[0]


def test_collisions_cancel_moves_and_are_counted() -> None:
    core = _core()
    core.pos[0, 0] = [9.8, 0.0]  # 0.2 m from the outlet wall: a step +x would touch it
    before = core.distance.copy()
    rewards, _, _ = core.step(np.array([[0]]))
    np.testing.assert_allclose(core.pos[0, 0], [9.8, 0.0])
    assert core.collision[0, 0] and core.agent_infos()[0][0]["collision"]
    assert rewards[0, 0] == pytest.approx(-0.05 - 0.5 + (before[0, 0] - core.distance[0, 0]) / 0.25)
    boxes = _core(obstacles="standard")
    boxes.pos[0, 0] = [2.75, -1.2]  # 0.25 m left of the first box
    boxes.step(np.array([[0]]))
    np.testing.assert_allclose(boxes.pos[0, 0], [2.75, -1.2])
    assert boxes.collisions[0] == 1 and boxes.observations()[0, 0, 11] < 0.2  # the +x range sensor sees the box
    boxes.step(np.array([[4]]))  # away from it: moves
    np.testing.assert_allclose(boxes.pos[0, 0], [2.5, -1.2])


# ----------------------------------------------------------------------------------------------- vec env, learning
def test_native_vec_env_and_a_short_ppo_run() -> None:
    env = make_vec_env("OdorSource-Low-v0", n_envs=2, seed=0)
    assert env.num_envs == 2 and env.observation_space.shape == (27,)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(256)
    obs, _, _, infos = env.step(np.zeros(2, dtype=np.int64))
    assert obs.shape == (2, 27) and {"wind", "detected", "heading", "LB"} <= set(infos[0])
    env.close()


def test_baselines_order_and_lb_bounds_the_steps() -> None:
    """Surge-cast beats the random walk on Low; LB <= steps in every successful episode."""
    env = make_vec_env("OdorSource-Low-v0", n_envs=50, seed=0)
    surge = evaluate_episodes(reference_policy(env, "surge_cast"), env, 200, seed=0)
    env.action_space.seed(0)
    rand = evaluate_episodes(random_policy(env), env, 200, seed=0)
    env.close()
    sr = {name: np.mean([m["success"] for m in r.metrics]) for name, r in (("surge_cast", surge), ("random", rand))}
    print("SR over 200 episodes (Low, seed 0):", sr)
    assert sr["surge_cast"] > 0.9 and sr["surge_cast"] > sr["random"] + 0.3
    for result in (surge, rand):
        assert all(m["LB"] <= m["steps"] for m in result.metrics if m["success"])


def test_evaluate_cli_prints_the_summary_json(capsys: pytest.CaptureFixture[str]) -> None:
    evaluate_main(["--env", "OdorSource-Low-v0", "--policy", "sweep", "-n", "20", "--seed", "0", "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {"SR", "ASS", "ASS_all", "efficiency", "collisions", "episodes"} <= set(summary)
    assert summary["episodes"] == 20 and 0.0 <= summary["SR"] <= 1.0
    assert summary["ASS_all"] >= summary["ASS"] - 1e-9


# --------------------------------------------------------------------------------------------------------- render
def test_render_frame() -> None:
    env = OdorSourceEnv(render_mode="rgb_array", obstacles="standard", warmup=5.0)
    env.reset(seed=0)
    first = env.render()
    env.step({"robot_0": 4})
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape == (400, 640, 3)
    assert first is not None and (first != frame).any()
    env.close()
