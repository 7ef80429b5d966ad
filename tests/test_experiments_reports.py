"""The committed reports are what the studies render from the committed ``result.json`` files (and cached
evaluations): each report command of :mod:`sb3_marl.experiments.regenerate_reports`, run on a copy of ``results/``,
writes the committed Markdown byte for byte."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.regenerate_reports import COMMANDS, render_json_reports

RESULTS = Path(__file__).resolve().parents[1] / "results"
#: Reports whose committed text needs inputs that are not committed: a Table 2 report of an older layout.
NOT_FROM_COMMITTED = {"long_6v4/table2.md"}


@pytest.fixture(scope="module")
def results_copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``results/`` without its reports and figures."""
    copy = tmp_path_factory.mktemp("reports") / "results"
    shutil.copytree(RESULTS, copy, ignore=shutil.ignore_patterns("*.png", "*.md"))
    return copy


REPORTS = list(COMMANDS)


@pytest.mark.parametrize(("folder", "command"), REPORTS, ids=[f"{f or 'results'}:{c.split()[0]}" for f, c in REPORTS])
def test_a_report_command_rewrites_the_committed_report(results_copy: Path, folder: str, command: str) -> None:
    out = results_copy / folder
    assert experiments_main([*command.split(), "--results", str(out)]) == 0
    names = {"table2": "table2.md", "seeds": "table2_seeds.md", "table3": "table3.md", "crossplay": "crossplay.md"}
    names["warehouse"] = "warehouse.md"
    name = names.get(command.split()[0])
    if name is None and "large_low" in command.split():
        name = "osl_large.md"  # the large hall's conditions only: their own report
    reports = [name] if name else ["osl.md", "osl_obstacles.md"] if folder == "" else ["osl_obstacles.md"]
    for report in reports:
        rel = str(Path(folder) / report)
        if rel in NOT_FROM_COMMITTED:
            continue
        assert (out / report).read_text() == (RESULTS / rel).read_text(), rel


def test_the_reports_of_json_records_are_the_committed_ones(results_copy: Path) -> None:
    rendered = render_json_reports(results_copy)
    assert set(rendered) == {"evasion.md", "clone_fit.md", "osl_large_calibration.md"}
    for name, text in rendered.items():
        assert text == (RESULTS / name).read_text(), name
