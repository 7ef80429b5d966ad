"""
The large odor hall's ablation (issue 24): ``osl --conditions large_*`` on the shared study core, the fixed episodes
every method is evaluated on (the calibration's), the report's rows, t-tests and bars, the SR-vs-step-limit plot, and
``--aggregate-only`` from the records a results folder keeps.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from sb3_marl.experiments.cli import build_parser
from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.core.run_base import write_json
from sb3_marl.experiments.osl.calibration import JSON_NAME, first_success_steps, registered_kwargs
from sb3_marl.experiments.osl.fixed_episodes import evaluate_heuristic_fixed
from sb3_marl.experiments.osl.grid import LARGE_CONDITIONS, STANDARD_CONDITIONS, build_osl_grid
from sb3_marl.experiments.osl.heuristics import heuristic_path, run_heuristics
from sb3_marl.experiments.osl.large_report import SR_PLOT_NAME, plot_sr, render_markdown
from sb3_marl.registry import ALGOS

LOW = "OdorSource-Large-Low-v0"


def test_the_conditions_axis_has_the_large_hall_but_runs_the_standard_six_by_default() -> None:
    parser = build_parser()
    assert parser.parse_args(["osl"]).conditions == list(STANDARD_CONDITIONS)
    args = parser.parse_args(["osl", "--conditions", *LARGE_CONDITIONS])
    runs, missing = build_osl_grid(["ppo", "avwppo"], args.conditions, [0], ALGOS)
    assert not missing and len(runs) == 12
    assert {spec.env_id for spec in runs} == {f"OdorSource-Large-{n}-v0" for n in ("Low", "Medium", "High")} | {
        f"OdorSource-Large-Obstacles-Wind{u}-v0" for u in ("0.25", "0.5", "1.0")
    }
    assert runs[0].name == "ppo_large_low_s0" and runs[0].module == "sb3_marl.experiments.osl.run_osl"
    with pytest.raises(SystemExit) as err:
        parser.parse_args(["osl", "--conditions", "large_nowhere"])
    assert err.value.code == 2


@pytest.mark.parametrize("policy", ["surge_cast", "sweep"])
def test_the_fixed_episodes_are_the_calibrations(policy: str) -> None:
    summary = evaluate_heuristic_fixed(policy, LOW, 3, 10_000)
    assert summary["first_success"] == first_success_steps(registered_kwargs(LOW), policy, 3, 10_000, 400).tolist()
    assert summary["episodes"] == 3 and summary["max_cycles"] == 400
    first = np.array(summary["first_success"])
    assert summary["SR"] == pytest.approx(float((first > 0).mean()))


def test_a_heuristic_cell_of_the_same_episodes_comes_from_the_calibration_record(tmp_path: Path) -> None:
    first = [50, -1, 420, 399]  # 420: found only after the id's step limit of 400
    cells = {"registered": {LOW: {"sweep": {"first_success": first}}}}
    record: dict[str, Any] = {"final": {"episodes": 4, "seed": 10_000, "max_steps": 500, "cells": cells}}
    write_json(tmp_path / JSON_NAME, record)
    lines: list[str] = []
    run_heuristics(tmp_path, ["sweep"], ["large_low"], 4, echo=lines.append)
    data = json.loads(heuristic_path(tmp_path, "sweep", "large_low").read_text())
    assert data["first_success"] == [50, -1, -1, 399] and data["SR"] == 0.5 and data["ASS"] == pytest.approx(224.5)
    assert data["ASS_all"] == pytest.approx((50 + 400 + 400 + 399) / 4) and data["source"].startswith(JSON_NAME)
    assert "from osl_large_calibration.json" in lines[-1]
    lines.clear()
    run_heuristics(tmp_path, ["sweep"], ["large_low"], 4, echo=lines.append)  # cached
    assert lines == ["1 heuristic cells: 0 to evaluate"]
    run_heuristics(tmp_path, ["sweep"], ["large_low"], 2, echo=lines.append)  # other episodes: evaluated anew
    assert json.loads(heuristic_path(tmp_path, "sweep", "large_low").read_text())["episodes"] == 2


def _result(name: str, seed: int, first: list[int], minutes: float) -> dict[str, Any]:
    found = np.array(first) > 0
    return {
        "scenario": "large_low",
        "paper_name": name,
        "seed": seed,
        "timesteps": 1_000_000,
        "train_wall_time_s": 60.0 * minutes,
        "final_eval": {
            "SR": float(found.mean()),
            "ASS": float(np.array(first)[found].mean()),
            "ASS_all": float(np.where(found, first, 400).mean()),
            "efficiency": 0.5,
            "collisions": 0.0,
            "episodes": len(first),
            "first_success": first,
        },
    }


def test_the_report_tests_against_ppo_and_checks_the_bars(tmp_path: Path) -> None:
    results = [_result("ppo", s, [100 + 10 * s, 120, -1, 90], 15.0) for s in range(3)]
    results += [_result("avwppo", s, [40 + s, 50, 60, 45 + 2 * s], 18.0 + s) for s in range(3)]
    heuristic_path(tmp_path, "surge_cast", "large_low").parent.mkdir(parents=True)
    write_json(heuristic_path(tmp_path, "surge_cast", "large_low"), {"SR": 1.0, "ASS": 70.0, "episodes": 4})
    text = render_markdown(results, tmp_path, ["large_low"], ["ppo", "avwppo", "surge_cast"])
    assert (
        "| PPO | 3 | 1000000 | 15.0 ± 0.0 | 4 | 75.0 ± 0.0% | 106.7 ± 3.3 |" in text
        and "| surge-cast | - | - | - | 4 | 100.0% | 70.0 |" in text
    )
    row = next(line for line in text.splitlines() if line.startswith("| large_low | AVW-PPO | PPO |"))
    ppo_ass = [np.mean([100 + 10 * s, 120, 90]) for s in range(3)]
    avw_ass = [np.mean([40 + s, 50, 60, 45 + 2 * s]) for s in range(3)]
    p = stats.ttest_ind(avw_ass, ppo_ass).pvalue
    assert row.startswith("| large_low | AVW-PPO | PPO | +25 |")  # SR: 100 % against 75 % on every seed
    assert f"| {np.mean(avw_ass) - np.mean(ppo_ass):+.3g} | {p:.3g}* |" in row and p < 0.05
    bars = next(line for line in text.splitlines() if line.startswith("| large_low | 100.0 ± 0.0% | 100.0% |"))
    assert bars.endswith("| 49.5 ± 0.8 | 70.0 | 20.0 | ok | ok | ok |") and "All three bars hold on 1 of 1 id(s)" in text
    assert plot_sr(results, tmp_path, ["large_low"], ["ppo", "avwppo"]) == [tmp_path / SR_PLOT_NAME]


def test_the_command_reports_finished_runs_beside_a_fresh_heuristic_cell(tmp_path: Path) -> None:
    """The command over finished runs (their ``result.json`` and blocks, as a results folder keeps them): it skips them,
    evaluates the heuristic on the fixed episodes, and writes the report, the SR plot and the curves."""
    for name, first in (("ppo", [100, -1, 90]), ("avwppo", [40, 50, 60])):
        for seed in range(2):
            run = tmp_path / "osl" / "runs" / f"{name}_large_low_s{seed}"
            run.mkdir(parents=True)
            write_json(run / "result.json", _result(name, seed, first, 10.0))
            (run / "episode_blocks.csv").write_text("timesteps,success,steps\n2000,0.1,380\n4000,0.4,250\n")
    argv = ["osl", "--seeds", "2", "--algos", "ppo", "avwppo", "surge_cast", "--conditions", "large_low"]
    assert experiments_main([*argv, "--eval-episodes", "3", "--results", str(tmp_path)]) == 0
    text = (tmp_path / "osl_large.md").read_text()
    assert "| PPO | 2 | 1000000 | 10.0 ± 0.0 | 3 | 66.7 ± 0.0% |" in text and "| AVW-PPO | 2 |" in text
    surge = first_success_steps(registered_kwargs(LOW), "surge_cast", 3, 10_000, 400)
    assert f"| surge-cast | - | - | - | 3 | {100 * (surge > 0).mean():.1f}% |" in text
    assert "| large_low | PPO+AV |" not in text and "| large_low | AVW-PPO | PPO | +33.3 |" in text
    for png in ("osl_large_sr_vs_steps_all.png", "osl_large_curves.png"):
        assert (tmp_path / png).stat().st_size > 1000
    assert not (tmp_path / "osl.md").exists()


@pytest.mark.slow  # two training subprocesses, their evaluations and an aggregation: about 70 s on 2 busy cores
def test_the_command_runs_end_to_end_and_rebuilds_from_the_kept_records(tmp_path: Path) -> None:
    """Two methods, one large id, a tiny budget: runs, heuristic cell, report, plots; then ``--aggregate-only`` from
    what a results folder keeps (``result.json``, ``episode_blocks.csv``, the heuristic cells) writes the same report."""
    cmd = [sys.executable, "-m", "sb3_marl.experiments", "osl", "--seeds", "1", "--jobs", "2", "--algos", "ppo", "avwppo"]
    cmd += ["surge_cast", "--conditions", "large_low", "--timesteps", "2048", "--eval-episodes", "3"]
    out = subprocess.run([*cmd, "--results", str(tmp_path)], capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    for name in ("ppo_large_low_s0", "avwppo_large_low_s0"):
        final = json.loads((tmp_path / "osl" / "runs" / name / "result.json").read_text())["final_eval"]
        assert len(final["first_success"]) == 3 and final["max_cycles"] == 400 and final["seed"] == 10_000
    surge = json.loads(heuristic_path(tmp_path, "surge_cast", "large_low").read_text())
    assert surge["first_success"] == first_success_steps(registered_kwargs(LOW), "surge_cast", 3, 10_000, 400).tolist()
    text = (tmp_path / "osl_large.md").read_text()
    assert "## large_low (`OdorSource-Large-Low-v0`, T = 400)" in text
    assert "| PPO | 1 | 2048 |" in text and "| AVW-PPO | 1 | 2048 |" in text and "| surge-cast | - | - | - | 3 |" in text
    assert "| large_low | AVW-PPO | PPO |" in text and "## Quality bars (issue 24)" in text
    for png in ("osl_large_sr_vs_steps_all.png", "osl_large_curves.png"):
        assert (tmp_path / png).stat().st_size > 1000
    assert not (tmp_path / "osl.md").exists() and not (tmp_path / "osl_obstacles.md").exists()

    kept = tmp_path.parent / "kept"
    ignore = shutil.ignore_patterns("train", "run.log", "episode_metrics.csv", "*.md", "*.png")
    shutil.copytree(tmp_path, kept, ignore=ignore)
    assert experiments_main([*cmd[3:], "--aggregate-only", "--results", str(kept)]) == 0
    assert (kept / "osl_large.md").read_text() == text
    assert (kept / "osl_large_curves.png").is_file() and (kept / "osl_large_sr_vs_steps_all.png").is_file()
