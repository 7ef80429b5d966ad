"""The Table 2 runner (``python -m sb3_marl.experiments table2``) on a tiny grid, and its statistics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sb3_marl.experiments.cli import main
from sb3_marl.experiments.core.metrics import last_window_summary, mean_curve, moving_average
from sb3_marl.experiments.core.stats import ttest
from sb3_marl.experiments.table2.grid import GRID, PAPER_MADDPG
from sb3_marl.experiments.table2.grid import build_table2_grid as build_grid
from sb3_marl.experiments.table2.report import PAPER_TABLE2, render_markdown
from sb3_marl.experiments.table2.stats import Cell, best_baseline, compare

TINY = ["table2", "--algos", "maddpg", "ac", "--scenarios", "2v2", "--seeds", "2", "--timesteps", "3000"]
TINY += ["--eval-episodes", "20", "--jobs", "2"]
RUNS = ("maddpg_2v2_s0", "maddpg_2v2_s1", "ac_2v2_s0", "ac_2v2_s1")


@pytest.fixture(scope="module")
def tiny_grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """:return: the results folder of the tiny grid, run once, and a leftover file of a fake interrupted run"""
    results = tmp_path_factory.mktemp("experiments") / "results"
    leftover = results / "runs" / "ac_2v2_s1" / "leftover.txt"  # an interrupted run: no result.json
    leftover.parent.mkdir(parents=True)
    leftover.write_text("half a run")
    assert main([*TINY, "--results", str(results)]) == 0
    return results, leftover


def test_result_files(tiny_grid: tuple[Path, Path]) -> None:
    results, leftover = tiny_grid
    assert not leftover.exists(), "an unfinished run folder must be re-run from scratch"
    for run in RUNS:
        run_dir = results / "runs" / run
        data = json.loads((run_dir / "result.json").read_text())
        for key in ("algo", "paper_name", "config", "scenario", "seed", "timesteps", "wall_time_s", "agent_steps_per_s"):
            assert key in data, key
        assert data["paper_name"] == run.split("_")[0]
        assert data["algo"] == GRID[data["paper_name"]].algo
        assert data["config"] == "paper" and data["scenario"] == "2v2" and data["seed"] == int(run[-1])
        assert data["timesteps"] >= 3000 and data["agent_steps_per_s"] > 0
        training, final = data["training_eval"], data["final_eval"]
        assert training["complete"] is False and training["episodes_used"] == training["episodes_total"] > 0
        assert "note" in training
        assert final["episodes"] == 20 and final["seed"] == 10_000
        for block in (training, final):
            assert 0.0 <= block["MHR"] <= block["MSR"] <= 1.0
            assert math.isfinite(block["MAR"])
        episodes = pd.read_csv(run_dir / "episode_metrics.csv")
        assert len(episodes) == training["episodes_total"]
        assert {"timesteps", "MHR", "MSR", "MAR"} <= set(episodes.columns)
        assert episodes["timesteps"].is_monotonic_increasing


def test_table_and_plots(tiny_grid: tuple[Path, Path]) -> None:
    results, _ = tiny_grid
    table = (results / "table2.md").read_text()
    assert "MAR paper" in table and "MHR paper" in table and "MSR paper" in table
    rows = {line.split("|")[2].strip(): line for line in table.splitlines() if line.startswith("| 2v2 | ")}
    assert {"MADDPG", "AC"} <= set(rows)
    assert "62.24 ± 0.95*" in rows["MADDPG"] and "0.16 ± 0.02%*" in rows["MADDPG"]
    assert "-53.23 ± 0.52" in rows["AC"] and "67.86 ± 0.62%" in rows["AC"]
    assert "best baseline" in table
    for metric in ("MHR", "MSR", "MAR"):
        png = results / f"table2_{metric}.png"
        assert png.stat().st_size > 1000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_second_invocation_skips(tiny_grid: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    results, _ = tiny_grid
    before = {run: (results / "runs" / run / "result.json").stat().st_mtime_ns for run in RUNS}
    capsys.readouterr()
    assert main([*TINY, "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert "4 finished before (skipped), 0 to run" in out
    after = {run: (results / "runs" / run / "result.json").stat().st_mtime_ns for run in RUNS}
    assert before == after


def test_grid_mapping() -> None:
    specs, missing = build_grid(["maddpg", "ddpg", "iql", "ac", "vdn"], ["2v2", "6v4"], range(3), {"maddpg", "dqn", "a2c"})
    assert missing == ["vdn"]
    assert len(specs) == 4 * 2 * 3
    assert [s.name for s in specs[:4]] == ["ac_2v2_s0", "iql_2v2_s0", "ddpg_2v2_s0", "maddpg_2v2_s0"]
    ddpg = next(s for s in specs if s.row.name == "ddpg")
    assert ddpg.row.algo == "maddpg" and ddpg.row.hyperparams == {**PAPER_MADDPG, "local_critic": True}
    argv = ddpg.argv(Path("out"))
    params = argv[argv.index("-params") + 1 : argv.index("--env-kwargs")]
    assert "local_critic:true" in params and "learning_rate:0.01" in params and "train_freq:100" in params
    assert 'attacker_order:"index"' in argv and "event_bonus:0.0" in argv  # the paper's game, not the zoo's tuned one
    assert argv[argv.index("--env") + 1] == "DefenseAttack-2v2-v0"
    iql = next(s for s in specs if s.row.name == "iql")
    assert iql.row.algo == "dqn" and iql.argv(Path("o"))[-1] == 'action_type:"discrete"'
    assert {row.config for row in GRID.values()} == {"paper", "tuned", "tuned, 2 updates"}
    # each tuned MADDPG row names its updates; the zoo blocks are the `maddpg_tuned` row's but in 5v3 (`maddpg_2updates`)
    from sb3_marl.config import load_hyperparams

    zoo = Path(__file__).parents[1] / "zoo_configs" / "maddpg.yml"
    for scenario in ("2v2", "3v2", "5v3", "6v4"):
        _, block = load_hyperparams(zoo, "maddpg", f"DefenseAttack-{scenario}-v0")
        row = GRID["maddpg_2updates" if scenario == "5v3" else "maddpg_tuned"]
        assert {key: block.get(key, 1) for key in ("batch_size", "gradient_steps")} == row.hyperparams, scenario
    assert GRID["maddpg_2updates"].hyperparams == {"batch_size": 512, "gradient_steps": 2}
    assert GRID["ddpg_tuned"].hyperparams == {**GRID["maddpg_tuned"].hyperparams, "local_critic": True}
    assert set(PAPER_TABLE2["5v3"]) == {"ac", "iql", "vdn", "ddpg", "maddpg"}
    with pytest.raises(KeyError):
        build_grid(["qmix"], ["2v2"], range(1), {"maddpg"})


def test_ttest_synthetic() -> None:
    t, p = ttest([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    reference = stats.ttest_ind([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert t == pytest.approx(-3.6742, abs=1e-4) and p == pytest.approx(reference.pvalue) and p < 0.05
    assert ttest([62.0, 62.1, 61.9, 62.3], [58.0, 59.0, 58.5, 60.0])[1] < 0.05
    assert ttest([1.0, 2.0, 3.0], [1.5, 2.5, 2.0])[1] > 0.05
    assert math.isnan(ttest([1.0], [2.0, 3.0])[1])
    cells = {
        "maddpg": Cell({"MAR": [62.0, 62.1, 61.9], "MHR": [0.1, 0.2, 0.15], "MSR": [0.3, 0.4, 0.2]}),
        "ddpg": Cell({"MAR": [58.0, 59.0, 58.5], "MHR": [2.0, 1.9, 2.1], "MSR": [3.0, 4.0, 5.0]}),
        "iql": Cell({"MAR": [43.0, 44.0, 42.0], "MHR": [6.0, 6.5, 5.5], "MSR": [10.0, 11.0, 12.0]}),
        "ac": Cell({"MAR": [-53.0, -54.0], "MHR": [67.0, 68.0], "MSR": [87.0, 88.0]}),
    }
    assert best_baseline(cells) == "ddpg"
    comparison = compare(cells)
    assert comparison is not None and comparison.baseline == "ddpg"
    assert comparison.pvalues["MHR"] == pytest.approx(stats.ttest_ind([0.1, 0.2, 0.15], [2.0, 1.9, 2.1]).pvalue)
    assert comparison.star("MAR") == comparison.star("MHR") == "*"
    assert compare({"maddpg": cells["maddpg"]}) is None


def test_window_summary_and_curves() -> None:
    frame = pd.DataFrame({"timesteps": np.repeat(np.arange(1, 751), 2) * 80, "MHR": 0.0, "MSR": 0.0, "MAR": 1.0})
    frame.loc[500:, "MHR"] = 1.0  # the last 1000 of 1500 episodes
    summary = last_window_summary(frame, window=1000)
    assert summary["complete"] and summary["episodes_used"] == 1000 and summary["MHR"] == 1.0
    short = last_window_summary(frame.head(10), window=1000)
    assert not short["complete"] and short["episodes_used"] == 10 and "note" in short
    x, y = moving_average(frame, "MHR", window=1000)
    assert len(x) == 750 and np.all(np.diff(x) > 0) and y[-1] == 1.0
    grid, mean = mean_curve([(x, y), (x, np.zeros_like(y))], points=50)
    assert len(grid) == 50 and mean[-1] == pytest.approx(0.5)


def test_maddpg_is_tested_against_the_best_baseline_of_its_own_config() -> None:
    def result(name: str, seed: int, mhr: float) -> dict[str, object]:
        block = {"MHR": mhr, "MSR": 2 * mhr, "MAR": 1.0 - mhr}
        return {
            "paper_name": name,
            "scenario": "5v3",
            "seed": seed,
            "timesteps": 1000,
            "training_eval": block,
            "final_eval": block,
        }

    mhr = {"maddpg": 0.40, "ac": 0.30, "maddpg_tuned": 0.05, "iql_tuned": 0.20, "vdn_tuned": 0.25}
    results = [result(name, seed, value + 0.01 * seed) for name, value in mhr.items() for seed in range(3)]
    text = render_markdown(results, ["5v3"], list(mhr))
    assert "| 5v3 | paper | final_eval | AC |" in text  # paper MADDPG against the paper's AC, not a tuned row
    assert "| 5v3 | tuned | final_eval | IQL |" in text  # tuned MADDPG against the best tuned baseline
    tuned_row = next(line for line in text.splitlines() if line.startswith("| 5v3 | MADDPG | tuned |"))
    assert "6.00 ± 1.00%*" in tuned_row  # significant, starred on the tuned MADDPG row


def test_a_run_finished_meanwhile_is_not_restarted(tmp_path: Path) -> None:
    """A run that another process finished after the grid was read is kept as it is, not wiped and run again."""
    from sb3_marl.experiments.core.runner import GridRunner

    specs, _ = build_grid(["maddpg"], ["2v2"], range(2), {"maddpg"})
    results = tmp_path / "results"
    first, second = (results / "runs" / spec.name for spec in specs)
    # Stands in for python: "runs" the first spec and, meanwhile, another process finishes the second one.
    fake = tmp_path / "fake_python"
    fake.write_text(
        "#!/bin/sh\n"
        f'mkdir -p {second} && echo \'{{"by": "other"}}\' > {second}/result.json\n'
        f'echo \'{{"by": "runner"}}\' > {first}/result.json\n'
    )
    fake.chmod(0o755)
    outcomes = GridRunner(results, jobs=1, python=str(fake), echo=lambda line: None).run(specs)
    assert [o.status for o in outcomes] == ["done", "skipped"]
    assert json.loads((second / "result.json").read_text()) == {"by": "other"}


def test_a_run_running_in_another_process_is_left_alone(tmp_path: Path) -> None:
    """While another runner's subprocess holds a run's lock (a second runner over the same grid), the run is skipped
    as busy and its folder untouched; once that process ends the lock is free and the run goes ahead."""
    import fcntl
    import subprocess

    from sb3_marl.experiments.core.runner import GridRunner

    specs, _ = build_grid(["maddpg"], ["2v2"], range(1), {"maddpg"})
    results = tmp_path / "results"
    run_dir = results / "runs" / specs[0].name
    run_dir.mkdir(parents=True)
    (run_dir / "partial.txt").write_text("being written by the other process")
    fake = tmp_path / "fake_python"
    fake.write_text(f'#!/bin/sh\necho \'{{"by": "runner"}}\' > {run_dir}/result.json\n')
    fake.chmod(0o755)
    runner = GridRunner(results, jobs=1, python=str(fake), echo=lambda line: None)
    with runner.lock_path(specs[0]).open("a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        # The lock is inherited by a child process (as the runner passes it to its subprocess) and outlives the parent.
        child = subprocess.Popen(["sleep", "30"], pass_fds=(held.fileno(),))
    try:
        assert [o.status for o in runner.run(specs)] == ["busy"]
        assert (run_dir / "partial.txt").is_file() and not (run_dir / "result.json").exists()
    finally:
        child.kill()
        child.wait()
    assert [o.status for o in runner.run(specs)] == ["done"]
    assert json.loads((run_dir / "result.json").read_text()) == {"by": "runner"}
