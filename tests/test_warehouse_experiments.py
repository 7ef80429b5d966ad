"""The warehouse runner (``python -m sb3_marl.experiments warehouse``) on a tiny grid in a temp dir."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sb3_marl.experiments.cli import main
from sb3_marl.experiments.warehouse.bars import best_checks, paper_checks, verdict
from sb3_marl.experiments.warehouse.blocks import block_value, episode_blocks
from sb3_marl.experiments.warehouse.grid import (
    PAPER_WAREHOUSE_MADDPG,
    WAREHOUSE_METRICS,
    build_warehouse_grid,
    episodes_to_timesteps,
)
from sb3_marl.experiments.warehouse.references import REFERENCE_FILE, thrust_reach

TINY = ["warehouse", "--algos", "maddpg", "ippo", "--scenarios", "Small-5", "--seeds", "1", "--episodes", "8"]
TINY += ["--eval-episodes", "4"]
RUNS = ("maddpg_Small-5_s0", "ippo_Small-5_s0")


@pytest.fixture(scope="module")
def tiny_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:return: the results folder of the tiny grid, run once"""
    results = tmp_path_factory.mktemp("warehouse") / "results"
    assert main([*TINY, "--results", str(results)]) == 0
    return results


def test_result_files(tiny_grid: Path) -> None:
    for run in RUNS:
        run_dir = tiny_grid / "warehouse" / "runs" / run
        data = json.loads((run_dir / "result.json").read_text())
        assert data["env_id"] == "Warehouse-Small-5-v0" and data["scenario"] == "Small-5" and data["seed"] == 0
        assert data["timesteps"] >= episodes_to_timesteps(8, "Small-5") == 1000
        assert data["agent_steps_per_s"] > 0 and data["wall_time_s"] > 0
        final = data["final_eval"]
        assert final["episodes"] == 4 and final["deterministic"] is True
        assert 0.0 < final["D_ep"] < 60.0 and 0.0 <= final["arrival_rate"] <= 1.0
        assert final["collisions_shelf"] >= 0 and final["lower_bound_steps"] > 0
        episodes = pd.read_csv(run_dir / "episode_metrics.csv")
        assert set(WAREHOUSE_METRICS) <= set(episodes.columns)
        assert len(episodes) >= 8 and episodes["D_ep"].between(0.0, 60.0).all()
        assert episodes["timesteps"].is_monotonic_increasing
    paper = json.loads((tiny_grid / "warehouse" / "runs" / RUNS[0] / "result.json").read_text())
    assert paper["config"] == "paper" and paper["n_envs"] == 1
    assert paper["config_yml"]["batch_size"] == 64 and paper["config_yml"]["learning_rate"] == 0.01
    assert paper["env_kwargs"]["collision_penalty"] == 0.0


def test_table_and_plots(tiny_grid: Path) -> None:
    table = (tiny_grid / "warehouse.md").read_text()
    main_table = table.split("\n\n")[2]  # title, legend, the table, then the bars
    rows = [line.split("|") for line in main_table.splitlines() if line.startswith("| Small-5 |")]
    names = [row[2].strip() for row in rows]
    assert names[:3] == ["`random`", "`straight_line`", names[2]] and names[2].startswith("`planner` (plan SoC")
    assert names[3].startswith("D_ep lower bound (L2 thrust: ") and names[4:] == ["MADDPG `maddpg`", "IPPO `ippo`"]
    header = next(line for line in table.splitlines() if line.startswith("| scenario |")).split("|")
    assert all(len(row) == len(header) for row in rows)
    d_ep = header.index(" D_ep ")
    values = {name: float(row[d_ep].split()[0]) for name, row in zip(names, rows, strict=True)}
    assert all(value > 0 for value in values.values())
    bound = values[names[3]]
    assert 3.0 < bound < values["`straight_line`"] < values["`random`"]  # no policy does better than the bound
    assert "wall time / run" in table and " min |" in rows[4][-3] + "|"
    bars = table.split("## Quality bars (issue 19)")[1]
    assert "| Small-5 | `ippo` (1 seed) |" in bars or "| Small-5 | `maddpg` (1 seed) |" in bars  # the best of the two
    assert "| Small-5 | `maddpg` (1 seed) | n/a |" in bars  # 8 episodes: no curve at 3000, so no convergence verdict
    reference = json.loads((tiny_grid / REFERENCE_FILE).read_text())
    policies = ("random", "straight_line", "planner", "lower_bound")
    assert set(reference) == {f"Warehouse-Small-5-v0|{p}|4|10000" for p in policies}
    for suffix in ("reward", "distance"):
        png = tiny_grid / f"warehouse_{suffix}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 1000


def test_second_invocation_skips(tiny_grid: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = {run: (tiny_grid / "warehouse" / "runs" / run / "result.json").stat().st_mtime_ns for run in RUNS}
    capsys.readouterr()
    assert main([*TINY, "--results", str(tiny_grid)]) == 0
    assert "2 finished before (skipped), 0 to run" in capsys.readouterr().out
    after = {run: (tiny_grid / "warehouse" / "runs" / run / "result.json").stat().st_mtime_ns for run in RUNS}
    assert before == after


def test_grid_mapping() -> None:
    specs, missing = build_warehouse_grid(
        ["maddpg", "maddpg_tuned", "mappo"], ["Small-5", "Large-10"], range(2), {"maddpg"}, episodes=3000
    )
    assert missing == ["mappo"] and len(specs) == 2 * 2 * 2
    assert [s.name for s in specs[:4]] == [
        "maddpg_Small-5_s0",
        "maddpg_tuned_Small-5_s0",
        "maddpg_Large-10_s0",
        "maddpg_tuned_Large-10_s0",
    ]
    assert specs[2].env_id == "Warehouse-Large-10-v0" and specs[2].timesteps == 3000 * 25 * 10
    argv = specs[0].argv(Path("out"))
    assert argv[argv.index("--env") + 1] == "Warehouse-Small-5-v0"
    params = argv[argv.index("-params") + 1 : argv.index("--env-kwargs")]
    assert {f"{k}:{json.dumps(v)}" for k, v in PAPER_WAREHOUSE_MADDPG.items()} == set(params)
    assert argv[argv.index("--metrics") + 1 :] == list(WAREHOUSE_METRICS)
    assert "-params" not in specs[1].argv(Path("out"))  # the tuned row is the zoo config
    with pytest.raises(KeyError):
        build_warehouse_grid(["maddpg"], ["Medium-5"], range(1), {"maddpg"})


def test_thrust_reach() -> None:
    from envs.warehouse.scenario import WarehouseConfig

    reach = thrust_reach(WarehouseConfig())
    assert reach[0] == pytest.approx(0.05) and reach[1] == pytest.approx(0.05 + 0.0875)
    assert np.diff(reach)[-1] == pytest.approx(0.2, abs=1e-3)  # terminal speed alpha dt^2 / damping


def test_episode_blocks() -> None:
    """A block is the mean over 50 episodes, i.e. the trailing moving average at its last episode; a short tail is
    dropped and a run shorter than the window has no value there."""
    frame = pd.DataFrame({"D_ep": [10.0] * 2950 + [4.0] * 50 + [1.0] * 10, "arrival_rate": 0.5})
    blocks = episode_blocks(frame)
    assert len(blocks) == 60 and blocks["episode"].iloc[-1] == 3000
    assert block_value(blocks, "D_ep", 3000) == pytest.approx(4.0) and block_value(blocks, "D_ep", 50) == 10.0
    assert block_value(episode_blocks(frame.head(2999)), "D_ep", 3000) is None
    assert block_value(blocks, "collisions_agv", 3000) is None and block_value(None, "D_ep", 3000) is None
    moving = frame["D_ep"].rolling(50).mean()
    np.testing.assert_allclose(blocks["D_ep"], moving.iloc[49::50].to_numpy()[:60])


def test_quality_bars() -> None:
    """The bars of issue 19 compare with the references of the same scenario; a missing figure is n/a, not a pass."""
    refs = {
        "straight_line": {"D_ep": 7.9, "collisions_shelf": 2.5, "collisions_agv": 5.2},
        "planner": {"D_ep": 10.4, "collisions_shelf": 1.6, "collisions_agv": 0.9},
    }
    good = {"D_ep": 7.7, "arrival_rate": 0.99, "collisions_shelf": 2.0, "collisions_agv": 5.2}
    assert verdict(best_checks(good, refs)) == "yes"
    checks = best_checks({**good, "D_ep": 7.9}, refs)  # not strictly below the straight-line controller
    assert [c.passed for c in checks] == [False, True, True, True] and verdict(checks) == "no"
    assert checks[0].cell == "no (7.90 >= 7.90)"
    assert verdict(best_checks({"D_ep": 7.0, "arrival_rate": 0.99}, refs)) == "n/a"
    converged = paper_checks({"D_ep": 7.8, "arrival_rate": 0.91}, 8.2, 8.0, refs)
    assert [c.passed for c in converged] == [True, True, True]
    assert paper_checks({"D_ep": 7.8, "arrival_rate": 0.91}, 8.5, 8.0, refs)[0].passed is False  # 6% apart
    assert paper_checks({"D_ep": 7.8, "arrival_rate": 0.91}, None, 8.0, refs)[0].passed is None
