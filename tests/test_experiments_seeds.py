"""``python -m sb3_marl.experiments seeds``: Table 2 over training seeds (``table2_seeds.md``), on synthetic results."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hostile import assert_refused, marker_path, payload, run_entry

from sb3_marl.experiments.cli import build_parser, main
from sb3_marl.experiments.core.runner import GridRunner
from sb3_marl.experiments.core.stats import sample_std, share_below
from sb3_marl.experiments.table2.grid import GRID, TABLE2_ALGOS, DefenseRunSpec
from sb3_marl.experiments.table2.report import PAPER_TABLE2
from sb3_marl.experiments.table2.seeds import PAPER_ROW, SeedEvaluation, collect_spreads, paper_value
from sb3_marl.experiments.table2.study import Table2SeedsStudy

#: Per seed (MHR, MSR) in %: against the paper's MADDPG in 5v3 (7.54 / 30.66), seeds 0 and 1 beat both, seed 2 only
#: the MHR, seed 3 only the MSR; the worst MHR is seed 3, the worst MSR seed 2.
VALUES = {0: (2.0, 10.0), 1: (5.0, 20.0), 2: (7.0, 40.0), 3: (9.0, 30.0)}


def result(seed: int, mhr: float, msr: float, episodes: int = 1000, **final: Any) -> dict[str, Any]:
    """:return: a ``result.json`` of ``maddpg_tuned`` in 5v3 with a final evaluation (MHR, MSR given in %)"""
    block = {"MHR": mhr / 100, "MSR": msr / 100, "episodes": episodes, "seed": 10_000, "deterministic_action": "argmax"}
    block.update(final)
    return {"paper_name": "maddpg_tuned", "scenario": "5v3", "seed": seed, "timesteps": 1_000_032, "final_eval": block}


def spec(seed: int, name: str = "maddpg_tuned", scenario: str = "5v3") -> DefenseRunSpec:
    return DefenseRunSpec(GRID[name], scenario, seed)


def write_runs(results: Path, runs: dict[str, Any]) -> None:
    """Write ``runs/<name>/result.json`` (a string is written as is)."""
    for name, data in runs.items():
        folder = results / "runs" / name
        folder.mkdir(parents=True)
        (folder / "result.json").write_text(data if isinstance(data, str) else json.dumps(data))


def test_the_shared_statistics() -> None:
    assert sample_std([10.0, 20.0, 40.0, 30.0]) == pytest.approx(math.sqrt(500 / 3))
    assert math.isnan(sample_std([1.0])) and math.isnan(sample_std([]))
    assert share_below([1.0, 2.0, 3.0, 4.0], 3.0) == 0.5  # strictly below: a tie does not beat the paper
    assert math.isnan(share_below([], 1.0))


def test_the_spread_of_known_seeds() -> None:
    specs = [spec(seed) for seed in range(4)]
    finished = [(spec(seed), result(seed, *VALUES[seed])) for seed in (3, 1, 0, 2)]  # any order: by seed
    spread = collect_spreads(specs, finished)[("5v3", "maddpg_tuned")]
    assert [e.seed for e in spread.evaluations] == [0, 1, 2, 3]
    assert spread.values("MSR") == pytest.approx([10.0, 20.0, 40.0, 30.0])
    assert spread.mean("MHR") == pytest.approx(5.75) and spread.mean("MSR") == pytest.approx(25.0)
    assert spread.std("MSR") == pytest.approx(math.sqrt(500 / 3))  # ddof = 1
    worst_mhr, worst_msr = spread.worst("MHR"), spread.worst("MSR")
    assert worst_mhr is not None and worst_mhr.seed == 3
    assert worst_msr is not None and worst_msr.seed == 2
    assert spread.paper("MSR") == (30.66, 1.99)
    assert spread.below_paper("MHR") == 0.75 and spread.below_paper("MSR") == 0.75
    assert spread.below_paper_all() == 0.5
    assert spread.without_result == [] and spread.unevaluated == []


def test_a_tie_names_the_lowest_seed_as_the_worst() -> None:
    finished = [(spec(seed), result(seed, 0.0, 0.0)) for seed in (2, 0, 1)]
    worst = collect_spreads([], finished)[("5v3", "maddpg_tuned")].worst("MSR")
    assert worst is not None and worst.seed == 0


def test_each_row_is_held_against_the_paper_row_of_its_method() -> None:
    assert set(PAPER_ROW) == set(GRID) and set(PAPER_ROW.values()) <= set(TABLE2_ALGOS)
    for name in TABLE2_ALGOS:
        assert PAPER_ROW[name] == name
    assert PAPER_ROW["maddpg_tuned"] == "maddpg" and PAPER_ROW["ddpg_tuned"] == "ddpg"
    assert PAPER_ROW["iql_tuned"] == "iql" and PAPER_ROW["vdn_tuned"] == "vdn"
    assert PAPER_ROW["ippo"] == PAPER_ROW["mappo"] == "maddpg"  # not in the paper: its best row
    assert paper_value("5v3", "ddpg_tuned", "MHR") == PAPER_TABLE2["5v3"]["ddpg"]["MHR"]
    assert paper_value("6v4", "maddpg_tuned", "MSR") == (31.80, 1.52)
    assert paper_value("9v9", "maddpg_tuned", "MSR") is None


@pytest.mark.parametrize(
    "final",
    [None, {"MHR": 0.1}, {"MHR": "0.1", "MSR": 0.2}, {"MHR": float("nan"), "MSR": 0.2}, {"MHR": True, "MSR": 0.2}, [1, 2]],
)
def test_a_result_without_a_usable_final_evaluation_is_left_out(final: Any) -> None:
    assert SeedEvaluation.from_result(0, {"final_eval": final}) is None


def test_settings_the_result_does_not_record_are_unknown() -> None:
    evaluation = SeedEvaluation.from_result(4, {"final_eval": {"MHR": 0.05, "MSR": 0.25, "episodes": "many"}})
    assert evaluation is not None
    assert evaluation.values == {"MHR": pytest.approx(5.0), "MSR": pytest.approx(25.0)}
    assert evaluation.episodes is None and evaluation.eval_seed is None and evaluation.action == ""


def test_the_report_from_result_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs: dict[str, Any] = {f"maddpg_tuned_5v3_s{seed}": result(seed, *VALUES[seed]) for seed in range(4)}
    runs["maddpg_tuned_5v3_s4"] = result(4, 1.0, 2.0, episodes=200)  # fewer evaluation episodes
    runs["maddpg_tuned_5v3_s5"] = {"paper_name": "maddpg_tuned", "scenario": "5v3", "seed": 5}  # no final evaluation
    runs["maddpg_tuned_5v3_s6"] = "{not json"  # unreadable: not finished
    runs["ddpg_tuned_5v3_s0"] = {**result(0, 3.0, 12.0), "paper_name": "ddpg_tuned"}
    write_runs(tmp_path, runs)
    argv = ["seeds", "--aggregate-only", "--seeds", "8", "--algos", "maddpg_tuned", "ddpg_tuned", "mappo"]
    assert main([*argv, "--scenarios", "5v3", "6v4", "--results", str(tmp_path)]) == 0
    assert "table2_seeds.md" in capsys.readouterr().out
    text = (tmp_path / "table2_seeds.md").read_text()
    summary = {
        tuple(c.strip() for c in line.split("|")[1:3]): line for line in text.splitlines() if line.startswith("| 5v3 |")
    }
    tuned = summary[("5v3", "MADDPG tuned")]
    # seeds 0-4: MHR 2, 5, 7, 9, 1 / MSR 10, 20, 40, 30, 2
    assert "| 5 | 4.80 ± 3.35% | 20.40 ± 15.19% | s3: 9.00% | s2: 40.00% | 4/5 (80%) | 4/5 (80%) | 3/5 (60%) |" in tuned
    assert tuned.endswith("| 7.54 ± 0.91% | 30.66 ± 1.99% |")
    ddpg = summary[("5v3", "DDPG tuned")]
    assert "| DDPG | 1 | 3.00% | 12.00% |" in ddpg and ddpg.endswith("| 10.52 ± 2.54% | 40.09 ± 8.35% |")  # one seed: no std
    section = text.split("## 5v3: MADDPG tuned (`maddpg_tuned`)")[1].split("\n## ")[0]
    assert "| 2 | 7.00% | 40.00% | 1000 | 10000 | argmax | 1000032 |" in section
    assert "| **worst seed** | s3: 9.00% | s2: 40.00% |" in section
    assert "| **paper's MADDPG** | 7.54 ± 0.91% | 30.66 ± 1.99% |" in section
    assert "different episode counts: 1000 (seeds 0..3), 200 (seed 4)" in section
    assert "no final evaluation (left out): 5." in section
    assert "without a `result.json` yet: 6, 7." in section
    assert "6v4" not in text.split("## Notes")[0]  # no result there: no table
    assert "- No result for MADDPG tuned (`maddpg_tuned`) in 6v4." in text
    assert "- No result for MAPPO tuned (`mappo`) in 5v3, 6v4." in text


def test_training_seeds_are_table2_runs() -> None:
    study = Table2SeedsStudy()
    args = build_parser().parse_args(["seeds", "--seeds", "10", "--scenarios", "5v3", "6v4", "--results", "out"])
    specs, missing = study.build(args)
    assert missing == []
    assert {s.row.name for s in specs} == {"maddpg_tuned"}  # the zoo config's row by default
    assert sorted({s.seed for s in specs}) == list(range(10)) and len(specs) == 20
    assert study.runner(args).run_dir(specs[0]) == GridRunner(Path("out")).run_dir(spec(0, scenario="5v3"))


@pytest.mark.parametrize(
    ("flags", "mention"),
    [
        (["--seeds", "0"], "--seeds 0"),
        (["--eval-episodes", "-3"], "--eval-episodes -3"),
        (["--jobs", "0"], "--jobs 0"),
        (["--timesteps", "0"], "--timesteps 0"),
        (["--aggregate-only", "--results", "{missing}"], "no such folder"),
        (["--results", "{file}"], "not a folder"),
    ],
)
def test_bad_flags_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], mention: str
) -> None:
    (tmp_path / "file").write_text("")
    flags = [flag.format(missing=tmp_path / "missing", file=tmp_path / "file") for flag in flags]
    with pytest.raises(SystemExit) as exit_info:
        main(["seeds", *flags])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("python -m sb3_marl.experiments seeds: error: ")
    assert mention in err
    assert not (tmp_path / "missing").exists()


def test_in_a_child_process_bad_flags_are_refused_and_result_files_are_data(tmp_path: Path) -> None:
    outcome = run_entry(["-m", "sb3_marl.experiments", "seeds", "--seeds", "0", "--results", str(tmp_path)], tmp_path)
    assert_refused(outcome, tmp_path, must_mention="--seeds 0")
    hostile = result(0, 1.0, 2.0)
    hostile["final_eval"]["MHR"] = payload(tmp_path)
    write_runs(tmp_path, {"maddpg_tuned_5v3_s0": hostile})
    argv = ["-m", "sb3_marl.experiments", "seeds", "--aggregate-only", "--seeds", "1", "--scenarios", "5v3"]
    outcome = run_entry([*argv, "--results", str(tmp_path)], tmp_path)
    assert outcome.returncode == 0, outcome.describe()
    assert not marker_path(tmp_path).exists()
    assert "no final evaluation (left out): 0." in (tmp_path / "table2_seeds.md").read_text()
