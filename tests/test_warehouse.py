"""Seed 000's warehouse: API and seeding, spawn, shelf contact, reward, calibration bands, planner, vec env, learning."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import max_cycles_test, parallel_api_test, parallel_seed_test

import envs
from envs.core.shelves import box_signed_distance
from envs.warehouse import WarehouseConfig, WarehouseCore, WarehouseEnv
from envs.warehouse.planning import SUBSTEPS, plan_copy
from envs.warehouse.spawning import spawn
from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, random_policy, reference_policy
from sb3_marl.vec_env import NativeVecEnv

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
ROOT = Path(__file__).resolve().parents[1]
IDS = ["Warehouse-Small-5-v0", "Warehouse-Small-10-v0", "Warehouse-Large-5-v0", "Warehouse-Large-10-v0"]
RIGHT = np.array([0.0, 1.0, 0.0, 0.0, 0.0])


def core_of(n_copies: int = 1, **kwargs: Any) -> WarehouseCore:
    core = WarehouseCore(WarehouseConfig(**kwargs), n_copies)
    core.reset(np.arange(n_copies), [np.random.default_rng(k) for k in range(n_copies)])
    return core


# ----------------------------------------------------------------------------------------------- PettingZoo API
@pytest.mark.parametrize("env_id", [*IDS, "Warehouse-None-5-v0"])
def test_parallel_api_and_seed(env_id: str) -> None:
    parallel_api_test(pettingzoo.make("parallel", env_id), num_cycles=60)
    parallel_seed_test(lambda: pettingzoo.make("parallel", env_id))


def test_rays_option_passes_the_api_test() -> None:
    parallel_api_test(WarehouseEnv(layout="large", n_agents=5, obs_rays=8, action_type="discrete"), num_cycles=30)


def test_max_cycles_truncates() -> None:
    import envs.warehouse_v0 as module

    max_cycles_test(module)


@pytest.mark.parametrize(("n", "size"), [(5, 14), (10, 24)])
def test_observation_size_and_order(n: int, size: int) -> None:
    env = WarehouseEnv(n_agents=n)
    obs, _ = env.reset(seed=0)
    assert all(o.shape == (size,) for o in obs.values())
    core = env.core
    o = core.observations()[0, 1]
    np.testing.assert_allclose(o[2:4], core.pos[0, 1], atol=1e-6)
    np.testing.assert_allclose(o[4:6], core.goal[0, 1] - core.pos[0, 1], atol=1e-6)
    np.testing.assert_allclose(o[6:8], core.pos[0, 0] - core.pos[0, 1], atol=1e-6)  # others in index order, self skipped
    np.testing.assert_allclose(o[8:10], core.pos[0, 2] - core.pos[0, 1], atol=1e-6)
    assert WarehouseEnv(n_agents=n, obs_rays=8).observation_space("agv_0").shape == (size + 8,)


def test_registered_ids() -> None:
    ids = envs.warehouse_ids()
    assert set(IDS) <= set(ids) and ids["Warehouse-Large-10-v0"] == {"layout": "large", "n_agents": 10}
    env = pettingzoo.make("parallel", "Warehouse-Large-10-v0")
    assert env.possible_agents == [f"agv_{i}" for i in range(10)] and len(env.core.shelves) == 25


# --------------------------------------------------------------------------------------------- spawn, physics
@pytest.mark.parametrize("layout", ["small", "large"])
def test_no_spawn_inside_shelves(layout: str) -> None:
    config = WarehouseConfig(layout=layout, n_agents=10)  # type: ignore[arg-type]
    r_a, r_g = config.agent_radius, config.target_radius
    for seed in range(100):
        agents, targets = spawn(np.random.default_rng(seed), config)
        agent_gap, _ = box_signed_distance(agents, config.shelf_centres, config.shelf_half)
        target_gap, _ = box_signed_distance(targets, config.shelf_centres, config.shelf_half)
        assert agent_gap.min() >= r_a and target_gap.min() >= r_g
        assert np.abs(agents).max() <= 1 - r_a and np.abs(targets).max() <= 1 - r_g
        pair = np.linalg.norm(agents[:, None] - agents[None], axis=-1) + np.eye(10) * 9
        assert pair.min() >= 2 * r_a + 0.02
        assert np.linalg.norm(agents - targets, axis=-1).min() >= r_a + r_g + 0.1


@pytest.mark.parametrize("layout", ["small", "large"])
def test_contact_keeps_agvs_out_of_shelves(layout: str) -> None:
    """Full thrust straight at a shelf for 100 steps: the centre never enters it and the body overlap stays small."""
    core = core_of(layout=layout, n_agents=1)
    centre = core.shelves[0]
    core.pos[0, 0] = centre - np.array([core.half + 0.3, 0.0])  # left of the shelf, level with its centre
    core.vel[0, 0] = 0.0
    deepest = np.inf
    for _ in range(100):
        core.step(RIGHT[None, None])
        gap = box_signed_distance(core.pos[0], core.shelves, core.half)[0].min()
        deepest = min(deepest, gap)
    assert deepest >= -1e-9  # the centre stays outside (at worst on the face, put there by keep_out)
    assert core.pos[0, 0, 0] < centre[0] - core.half  # still on the near side: no tunnelling
    gap_at_rest = box_signed_distance(core.pos[0], core.shelves, core.half)[0].min()
    assert core.config.agent_radius - gap_at_rest < 0.06  # soft MPE contact: about thrust / stiffness of overlap
    assert core.collisions_shelf[0] > 50  # and every step in contact is counted


def test_walls_are_hard() -> None:
    core = core_of(layout="none", n_agents=1)
    for _ in range(60):
        core.step(RIGHT[None, None])
    assert np.isclose(core.pos[0, 0, 0], 1 - core.config.agent_radius) and core.vel[0, 0, 0] == 0.0


def test_reward_is_eq_1_with_its_options() -> None:
    core = core_of(layout="none", n_agents=2)
    core.pos[0] = [[0.0, 0.0], [0.5, 0.5]]
    core.goal[0] = [[0.1, 0.0], [-0.5, -0.5]]  # AGV 0 touches its target (0.1 <= 0.115), AGV 1 does not
    stop = np.tile(np.eye(5)[4], (1, 2, 1))
    rewards, terminated, truncated = core.step(stop)
    d = np.linalg.norm(core.pos[0] - core.goal[0], axis=-1)
    np.testing.assert_allclose(rewards[0], [-d[0] + 2.0, -d[1]], rtol=1e-6)
    assert not terminated.any() and not truncated.any()
    again, _, _ = core.step(stop)
    assert again[0, 0] > 1.0  # per_step: paid again
    once = core_of(layout="none", n_agents=2, arrival_bonus="once", reward_sharing="team", collision_penalty=1.0)
    once.pos[0] = [[0.0, 0.0], [0.14, 0.0]]  # the AGVs overlap (0.14 < 0.15)
    once.goal[0] = [[0.0, 0.0], [0.9, 0.9]]
    push = np.array([[RIGHT, np.eye(5)[0]]])  # they drive into each other and stay in contact
    for bonus in (2.0, 0.0):  # the +2 is paid on the first contact only
        rewards, _, _ = once.step(push)
        d = np.linalg.norm(once.pos[0] - once.goal[0], axis=-1)
        overlap = float(np.linalg.norm(once.pos[0, 0] - once.pos[0, 1]) < 0.15)
        assert d[0] <= 0.115
        expected = -d.sum() + bonus - 1.0 * 2 * overlap  # team reward (eq. 2): both AGVs get the sum
        np.testing.assert_allclose(rewards[0], [expected, expected], rtol=1e-5)
    assert once.collisions_agv[0] == 2


def test_rays_read_walls_and_shelves() -> None:
    core = core_of(layout="small", n_agents=1, obs_rays=8)
    core.pos[0, 0] = [0.0, 0.45]  # between the two upper shelves, 0.25 from each face
    rays = core.ranges()[0, 0]
    r = core.config.agent_radius
    np.testing.assert_allclose(rays[0], (0.25 - r) / 0.5, atol=1e-6)  # +x: the right shelf
    np.testing.assert_allclose(rays[4], (0.25 - r) / 0.5, atol=1e-6)  # -x: the left shelf
    np.testing.assert_allclose(rays[2], (0.55 - r) / 0.5, atol=1e-6)  # +y: the wall
    assert rays[6] == 1.0  # -y: down the central aisle, nothing within range
    assert ((rays >= 0) & (rays <= 1)).all()


# ---------------------------------------------------------------------------------- metrics and calibration
def test_metrics_at_episode_end() -> None:
    env = pettingzoo.make("parallel", "Warehouse-Small-5-v0")
    env.reset(seed=3)
    for _ in range(25):
        _, _, terms, truncs, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    metrics = infos["agv_0"]["metrics"]
    keys = {"D_ep", "final_distance", "arrival_rate", "collisions_agv", "collisions_shelf", "reward_per_agent"}
    assert keys | {"path_length", "lower_bound_steps", "reward_team"} <= set(metrics)
    assert metrics["collisions_shelf"] == infos["agv_0"]["collisions_shelf"]
    assert 0.0 <= metrics["arrival_rate"] <= 1.0 and metrics["D_ep"] > 0


def test_calibration_bands() -> None:
    """SPEC 4.3: random D_ep in [22, 32]; the straight-line controller D_ep < 9 in the small layout."""
    env = make_vec_env("Warehouse-Small-5-v0", n_envs=50, seed=0)
    env.action_space.seed(0)
    random = evaluate_episodes(random_policy(env), env, n_eval_episodes=100).summary()
    straight = evaluate_episodes(reference_policy(env, "straight_line"), env, n_eval_episodes=100, seed=1).summary()
    print(
        f"random D_ep {random['D_ep']:.2f}, straight-line D_ep {straight['D_ep']:.2f} arrival {straight['arrival_rate']:.2f}"
    )
    assert 22.0 <= random["D_ep"] <= 32.0
    assert straight["D_ep"] < 9.0 and straight["arrival_rate"] > 0.9


def test_planner_plans_are_collision_free_and_arrive() -> None:
    config = WarehouseConfig(layout="small", n_agents=5)
    r_a = config.agent_radius
    for seed in range(10):
        starts, targets = spawn(np.random.default_rng(seed), config)
        plan = plan_copy(starts, targets, config)
        paths = plan.paths  # (N, H + 1, 2)
        gaps = np.linalg.norm(paths[:, None] - paths[None], axis=-1) + np.eye(5)[..., None] * 9
        assert gaps[:, :, SUBSTEPS:].min() >= 2 * r_a + 0.02  # after the first env step (starts are where they are)
        shelf_gap, _ = box_signed_distance(paths.reshape(-1, 2), config.shelf_centres, config.shelf_half)
        assert shelf_gap.min() >= r_a + 0.02
        assert plan.sum_of_costs >= plan.lower_bound
        if plan.failures == 0:
            assert (np.linalg.norm(paths[:, -1] - targets, axis=-1) <= config.arrival_distance).all()
    env = make_vec_env("Warehouse-Small-5-v0", n_envs=10, seed=0)
    policy = reference_policy(env, "planner")
    planner = evaluate_episodes(policy, env, n_eval_episodes=10).summary()
    straight = evaluate_episodes(reference_policy(env, "straight_line"), env, n_eval_episodes=10, seed=0).summary()
    print({k: round(v, 3) for k, v in planner.items()}, policy.summary())  # type: ignore[attr-defined]
    assert planner["arrival_rate"] >= 0.85
    assert planner["collisions_agv"] < straight["collisions_agv"] / 2


# ------------------------------------------------------------------------------------------ vec env, learning
def test_native_vec_env_equals_supersuit() -> None:
    kwargs = {"obs_rays": 8, "collision_penalty": 0.5}
    native = make_vec_env("Warehouse-Large-5-v0", n_envs=2, seed=3, env_kwargs=kwargs)
    stock = make_vec_env("Warehouse-Large-5-v0", n_envs=2, seed=3, env_kwargs=kwargs, native=False)
    assert isinstance(native, NativeVecEnv)
    np.testing.assert_array_equal(native.reset(), stock.reset())
    native.action_space.seed(0)
    for _ in range(55):
        actions = np.stack([native.action_space.sample() for _ in range(native.num_envs)])
        a, b = native.step(actions), stock.step(actions)
        for x, y in zip(a[:3], b[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        for info_a, info_b in zip(a[3], b[3], strict=True):
            if "episode" in info_a:
                assert info_a["episode"]["metrics"] == info_b["episode"]["metrics"]
    assert native.episode_counts.tolist() == [2, 2]
    native.close()
    stock.close()


@pytest.mark.parametrize("algo", ["ppo", "maddpg"])
def test_short_learning_run(algo: str) -> None:
    from stable_baselines3 import PPO

    from sb3_marl import MADDPG

    env = make_vec_env("Warehouse-Small-5-v0", n_envs=2, seed=0)
    if algo == "ppo":
        model: Any = PPO("MlpPolicy", env, n_steps=32, batch_size=64, policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    else:
        model = MADDPG("MlpPolicy", env, learning_starts=64, batch_size=64, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(256)
    result = evaluate_episodes(model, env, n_eval_episodes=2)
    assert len(result.metrics) == 2 and "D_ep" in result.metrics[0]
    env.close()


def test_evaluate_cli_json_keys() -> None:
    command = ["-m", "sb3_marl.evaluate", "--env", "Warehouse-Small-5-v0", "--policy", "straight_line", "-n", "4"]
    out = subprocess.run(
        [sys.executable, *command, "--seed", "0", "--json"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    keys = {"D_ep", "final_distance", "arrival_rate", "collisions_agv", "collisions_shelf", "reward_per_agent", "episodes"}
    assert keys <= set(summary) and summary["episodes"] == 4


def test_render_frame() -> None:
    from envs.warehouse.rendering import BACKGROUND, SIZE

    env = WarehouseEnv(render_mode="rgb_array", layout="large", n_agents=5)
    env.reset(seed=0)
    first = env.render()
    env.step({a: env.action_space(a).sample() for a in env.agents})
    second = env.render()
    assert isinstance(first, np.ndarray) and isinstance(second, np.ndarray)
    assert first.shape == (SIZE, SIZE, 3) and first.dtype == np.uint8
    assert (first != np.array(BACKGROUND, dtype=np.uint8)).any(axis=2).mean() > 0.1  # 25 shelves cover 16 %
    assert (first != second).any()
    env.close()
    vec = make_vec_env("Warehouse-Small-5-v0", n_envs=1, seed=0, env_kwargs={"render_mode": "rgb_array"})
    vec.reset()
    frame = vec.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (SIZE, SIZE, 3)
    vec.close()
