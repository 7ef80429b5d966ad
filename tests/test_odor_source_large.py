"""
The large odor hall (issue 24): the ``OdorSource-Large-*`` ids, their calibration bars on a fixed-seed sample, the
SR-vs-step-limit plot, and the seed-001 ids pinned bit for bit to their behaviour before the room became configurable.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pettingzoo
import pytest
from gymnasium.utils import seeding
from pettingzoo.test import parallel_api_test

import envs
from envs.odor_source import OdorSourceConfig, OdorSourceCore, OdorSourceEnv
from envs.odor_source.policies import REFERENCE_POLICIES
from envs.odor_source.scenario import STANDARD_OBSTACLES
from envs.odor_source.wind import MeanWindField
from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.osl.calibration import SURGE_MIN_SR, SWEEP_MAX_SR, first_success_steps, large_ids
from sb3_marl.experiments.osl.sr_plot import first_success_from_metrics, plot_sr_vs_steps, sr_curve

LARGE_IDS = large_ids()
OBSTACLE_IDS = [i for i in LARGE_IDS if "Obstacles" in i]
OPEN_IDS = [i for i in LARGE_IDS if i not in OBSTACLE_IDS]
#: The test sample: 200 episodes on seeds disjoint from the calibration's (10000 + k, k < 1000).
SAMPLE_EPISODES, SAMPLE_SEED = 200, 50_000


def _kwargs(env_id: str, **overrides: object) -> dict[str, object]:
    return {**envs.ODOR_SOURCE_SCENARIOS[env_id], **overrides}


def _sr(first: np.ndarray, limit: int) -> float:
    return float(sr_curve(first, limit)[limit])


# ---------------------------------------------------------------------------------------------------- the new ids
def test_large_ids_are_registered() -> None:
    assert LARGE_IDS == [
        "OdorSource-Large-Low-v0",
        "OdorSource-Large-Medium-v0",
        "OdorSource-Large-High-v0",
        "OdorSource-Large-Obstacles-Wind0.25-v0",
        "OdorSource-Large-Obstacles-Wind0.5-v0",
        "OdorSource-Large-Obstacles-Wind1.0-v0",
    ]
    for env_id in LARGE_IDS:
        assert pettingzoo.spec("parallel", env_id) is not None
        config = pettingzoo.make("parallel", env_id).config
        assert (config.room_length, 2 * config.room_half_width, config.max_cycles) == (20.0, 20.0, 400)
        assert config.warmup == pytest.approx(config.room_length / config.wind_speed)  # the plume has crossed the hall


@pytest.mark.parametrize("env_id", LARGE_IDS)
def test_large_ids_pass_the_parallel_api(env_id: str) -> None:
    parallel_api_test(pettingzoo.make("parallel", env_id), num_cycles=40)


def test_starts_lie_in_the_cone_downwind_of_the_source() -> None:
    config = OdorSourceConfig(**_kwargs("OdorSource-Large-Obstacles-Wind0.5-v0", warmup=1.0))  # type: ignore[arg-type]
    n = 300
    core = OdorSourceCore(config, n)
    core.reset(np.arange(n), [np.random.default_rng(k) for k in range(n)])
    source, start = core.source, core.pos[:, 0]
    (sx0, sx1), (sy0, sy1) = config.source_region
    assert ((source[:, 0] >= sx0) & (source[:, 0] <= sx1) & (source[:, 1] >= sy0) & (source[:, 1] <= sy1)).all()
    dx, dy = start[:, 0] - source[:, 0], start[:, 1] - source[:, 1]
    assert (np.abs(dy) <= math.tan(math.radians(20.0)) * dx + 1e-9).all() and (core.d0 >= 4.0).all()
    assert source[:, 0].max() - source[:, 0].min() > 12 and source[:, 1].max() - source[:, 1].min() > 15  # anywhere
    boxes = np.array(config.obstacle_boxes)
    assert not core.plume.field.in_solid(source[:, None]).any()
    # The standard layout stretched to the hall, on the 0.1 m grid (the fast solid-cell lookup applies).
    np.testing.assert_allclose(boxes[:, :2], np.array(STANDARD_OBSTACLES)[:, :2] * 2, atol=1e-9)
    assert MeanWindField(config.obstacle_boxes, 20.0, 10.0).aligned_with(boxes)


def test_config_checks_the_regions() -> None:
    config = OdorSourceConfig(source_region=[[1, 2], [-1, 1]])  # type: ignore[arg-type]
    assert config.source_region == ((1.0, 2.0), (-1.0, 1.0)) and hash(config)  # lists from YAML become tuples
    with pytest.raises(ValueError, match="source_region must lie inside the room"):
        OdorSourceConfig(source_region=((0.5, 12.0), (-2.0, 2.0)))
    with pytest.raises(ValueError, match="start_region must be"):
        OdorSourceConfig(start_region=(1.0, 2.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="min_start_distance"):
        OdorSourceConfig(source_region=((4.0, 5.0), (-1.0, 1.0)), start_region=((5.0, 6.0), (-1.0, 1.0)))
    with pytest.raises(ValueError, match="start_cone must be"):
        OdorSourceConfig(start_cone=90.0)
    with pytest.raises(ValueError, match="with start_cone, start_region must reach"):
        OdorSourceConfig(start_cone=20.0, start_region=((6.0, 9.5), (-1.0, 1.0)))  # sources at |y| up to 2 m
    assert OdorSourceConfig(start_cone=20.0).start_cone == 20.0  # SPEC's room admits a cone


# -------------------------------------------------------------------------------------------- calibration bars
def _sweep_with_plume(env_kwargs: dict[str, object], n: int, seed: int, max_steps: int) -> np.ndarray:
    """First-success steps of the sweep in the real env (``first_success_steps`` runs it without puffs)."""
    config = OdorSourceConfig(**{**env_kwargs, "max_cycles": max_steps})  # type: ignore[arg-type]
    core = OdorSourceCore(config, n)
    core.reset(np.arange(n), [seeding.np_random(seed + k)[0] for k in range(n)])
    assert core.plume.count.min() > 20  # a real plume
    actor = REFERENCE_POLICIES["sweep"](config, ["robot"] * n)
    first, start = np.full(n, -1), np.ones(n, dtype=bool)
    for t in range(1, max_steps + 1):
        actions = actor(core.observations().reshape(n, -1), start)
        start[:] = False
        found = core.step(actions.reshape(n, 1))[1]
        first[found & (first < 0)] = t
    return first


def test_the_sweep_never_needs_the_plume() -> None:
    """The sweep reads only its position and range sensors, and the source and start are drawn before the plume:
    without puffs it takes the same steps, so the calibration and the sample below run it without the plume."""
    for env_id in ("OdorSource-Large-Medium-v0", "OdorSource-Large-Obstacles-Wind1.0-v0"):
        real = _sweep_with_plume(_kwargs(env_id), 8, SAMPLE_SEED, 250)
        blank = first_success_steps(_kwargs(env_id), "sweep", 8, SAMPLE_SEED, 250)
        np.testing.assert_array_equal(real, blank)
        assert (real > 0).any()


@pytest.mark.parametrize("env_id", LARGE_IDS)
def test_the_blind_sweep_finds_the_source_at_most_half_the_time(env_id: str) -> None:
    """Calibrated on 1000 episodes (results/osl_large_calibration.md): 33.1 % in the open hall, 32.0 % around the
    obstacles at T = 400, 17-18 points under the bar; this 200-episode sample gives 33.5 % and 32.5 %."""
    limit = int(envs.ODOR_SOURCE_SCENARIOS[env_id]["max_cycles"])  # type: ignore[call-overload]
    first = first_success_steps(_kwargs(env_id), "sweep", SAMPLE_EPISODES, SAMPLE_SEED, limit)
    print(f"{env_id}: sweep SR({limit}) = {_sr(first, limit):.3f} over {SAMPLE_EPISODES} episodes")
    assert _sr(first, limit) <= SWEEP_MAX_SR


def _assert_surge_cast(env_id: str) -> None:
    limit = int(envs.ODOR_SOURCE_SCENARIOS[env_id]["max_cycles"])  # type: ignore[call-overload]
    first = first_success_steps(_kwargs(env_id), "surge_cast", SAMPLE_EPISODES, SAMPLE_SEED, limit)
    print(f"{env_id}: surge-cast SR({limit}) = {_sr(first, limit):.3f} over {SAMPLE_EPISODES} episodes")
    assert _sr(first, limit) >= SURGE_MIN_SR


@pytest.mark.parametrize("env_id", OPEN_IDS)
def test_surge_cast_finds_the_source_in_the_open_hall(env_id: str) -> None:
    """Calibrated on 1000 episodes: 98.9 / 96.6 / 91.9 % (Low / Medium / High) at T = 400, 12-19 points over the
    bar; this sample gives 99.0 / 98.5 / 93.5 %."""
    _assert_surge_cast(env_id)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", OBSTACLE_IDS)
def test_surge_cast_finds_the_source_around_the_obstacles(env_id: str) -> None:
    """The obstacle halls run the substepped plume (about 1 ms per decision): ``pytest -m slow``. Calibrated on 1000
    episodes: 91.2 / 94.8 / 95.8 % (U = 0.25 / 0.5 / 1.0 m/s), 11-16 points over the bar; this sample gives 92.0 /
    95.0 / 97.0 %."""
    _assert_surge_cast(env_id)


# -------------------------------------------------------------------------------------------------------- plot
def test_sr_curve_and_the_plot(tmp_path: Path) -> None:
    first = np.array([3, -1, 1, 5, 3])
    np.testing.assert_allclose(sr_curve(first, 5), [0.0, 0.2, 0.2, 0.6, 0.6, 0.8])
    metrics = [{"success": 1.0, "steps": 7}, {"success": 0.0, "steps": 300}]
    assert first_success_from_metrics(metrics) == [7, -1]
    curves: dict[str, dict[str, list[int]]] = {
        "A-v0": {"sweep": first.tolist(), "surge_cast": [1, 2, 2, -1], "my_model": [4, 4, 4, 4]},
        "B-v0": {"sweep": [2]},
    }
    path = plot_sr_vs_steps(curves, tmp_path / "sr.png", 5, {"A-v0": 4}, title="t")
    assert path.stat().st_size > 1000


def test_calibration_cli_writes_the_table_the_json_and_the_plot(tmp_path: Path) -> None:
    argv = ["osl_calibration", "--stage", "final", "--episodes", "3", "--ids", "OdorSource-Large-Low-v0"]
    status = experiments_main([*argv, "--policies", "sweep", "surge_cast", "--results", str(tmp_path)])
    data = json.loads((tmp_path / "osl_large_calibration.json").read_text())
    cell = data["final"]["cells"]["registered"]["OdorSource-Large-Low-v0"]
    assert set(cell) == {"sweep", "surge_cast"} and len(cell["sweep"]["first_success"]) == 3
    assert status in (0, 1)  # 3 episodes decide nothing about the bars
    text = (tmp_path / "osl_large_calibration.md").read_text()
    assert "`OdorSource-Large-Low-v0` | 400 |" in text and (tmp_path / "osl_large_sr_vs_steps.png").is_file()


# ---------------------------------------------------------------------------------------------- old ids pinned
def _fingerprint(env_id: str, policy: str | None, n_copies: int = 2, steps: int = 60) -> str:
    """Digest of a fixed-seed rollout: observations, infos, rewards, flags, metrics (random or scripted actions)."""
    core = OdorSourceEnv.make_core(n_copies, **envs.ODOR_SOURCE_SCENARIOS[env_id])
    n_robots = core.config.n_robots
    rngs = [np.random.default_rng(100 + k) for k in range(n_copies)]
    core.reset(np.arange(n_copies), rngs)
    actor = REFERENCE_POLICIES[policy](core.config, ["robot"] * (n_copies * n_robots), seed=0) if policy else None
    action_rng = np.random.default_rng(7)
    start = np.ones(n_copies * n_robots, dtype=bool)
    digest = hashlib.sha256()
    for _ in range(steps):
        obs = core.observations()
        digest.update(obs.tobytes())
        digest.update(json.dumps(core.agent_infos()).encode())
        if actor is None:
            actions = action_rng.integers(8, size=(n_copies, n_robots))
        else:
            actions = actor(obs.reshape(n_copies * n_robots, -1), start).reshape(n_copies, n_robots)
        start[:] = False
        rewards, terminated, truncated = core.step(actions)
        for array in (rewards, terminated, truncated):
            digest.update(array.tobytes())
        done = np.flatnonzero(terminated | truncated)
        if len(done):
            digest.update(json.dumps(core.metrics(done)).encode())
            core.reset(done, rngs)
            start.reshape(n_copies, n_robots)[done] = True
    return digest.hexdigest()[:16]


#: Computed with the code before the room, the regions and the start cone became config fields (commit 1e33d45).
PINNED = {
    ("OdorSource-Low-v0", None): "60225871f53e3ca7",
    ("OdorSource-Medium-v0", None): "703d11ba49c8384c",
    ("OdorSource-High-v0", None): "90858563a0b2dc4b",
    ("OdorSource-Obstacles-Wind0.25-v0", None): "88968a15e653a5f4",
    ("OdorSource-Obstacles-Wind0.5-v0", None): "6ca062f686f73bdd",
    ("OdorSource-Obstacles-Wind1.0-v0", None): "0b36f923ace614a3",
    ("OdorSource-Mixed-v0", None): "b5b471c045775ec6",
    ("OdorSource-Low-v0", "surge_cast"): "35ac85fda4c18ca3",
    ("OdorSource-Low-v0", "chemotaxis"): "210f27ab2c5123c7",
    ("OdorSource-Low-v0", "sweep"): "8ac9d5a918dd8128",
    ("OdorSource-Obstacles-Wind0.5-v0", "surge_cast"): "58a1a3d456d18989",
    ("OdorSource-Obstacles-Wind0.5-v0", "chemotaxis"): "e20044460756ca97",
    ("OdorSource-Obstacles-Wind0.5-v0", "sweep"): "272f6202cdad6cac",
}


@pytest.mark.parametrize(("env_id", "policy"), list(PINNED), ids=lambda v: str(v))
def test_seed_001_ids_are_unchanged(env_id: str, policy: str | None) -> None:
    assert _fingerprint(env_id, policy) == PINNED[env_id, policy]
