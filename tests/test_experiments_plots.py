"""The studies' figures: byte-stable, written only when their bytes change, and Table 3's legend outside the panels."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
import pytest

import sb3_marl.experiments
from sb3_marl.experiments.core import plots as core_plots
from sb3_marl.experiments.core.plots import pyplot, save_figure
from sb3_marl.experiments.core.run_base import EPISODES_FILE
from sb3_marl.experiments.table3 import plot as table3_plot
from sb3_marl.experiments.table3.grid import TeamRunSpec
from sb3_marl.experiments.table3.rows import TEAM_ROWS

OLD = 1_000_000_000  # an mtime long ago: a file that is rewritten gets a new one


def _figure() -> Any:
    fig, ax = pyplot().subplots()
    ax.plot([0, 1, 2], [1.0, 3.0, 2.0], label="a line")
    ax.legend()
    return fig


@pytest.mark.parametrize("suffix", ["png", "pdf", "svg"])
def test_saving_the_same_figure_twice_leaves_the_file_alone(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"figure.{suffix}"
    assert save_figure(_figure(), path, dpi=50)
    first = path.read_bytes()
    os.utime(path, (OLD, OLD))
    assert not save_figure(_figure(), path, dpi=50)  # same bytes: not written
    assert path.read_bytes() == first and path.stat().st_mtime == OLD
    assert matplotlib.__version__.encode() not in first  # no version stamp (Software / Creator / Producer)
    fig = _figure()
    fig.axes[0].set_title("changed")
    assert save_figure(fig, path, dpi=50)  # new data: written
    assert path.read_bytes() != first and path.stat().st_mtime != OLD


def _team_runs(tmp_path: Path) -> list[tuple[TeamRunSpec, Path]]:
    """Two rows x two scenarios x two seeds of synthetic training episodes."""
    rng = np.random.default_rng(0)
    runs = []
    for name in ("maddpg", "maddpg_tuned_ev_br"):
        for scenario in ("5v3", "6v4"):
            for seed in range(2):
                spec = TeamRunSpec(TEAM_ROWS[name], scenario, seed)
                folder = tmp_path / "runs" / spec.name
                folder.mkdir(parents=True)
                steps = np.arange(1, 301) * 100
                frame = pd.DataFrame({"timesteps": steps, **{m: rng.random(len(steps)) for m in ("MAR", "MHR", "MSR")}})
                frame.to_csv(folder / EPISODES_FILE, index=False)
                runs.append((spec, folder))
    return runs


def test_table3_plots_are_byte_stable_with_one_legend_below_the_panels(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    runs = _team_runs(tmp_path)
    seen: list[dict[str, Any]] = []

    def spy(fig: Any, path: Path, **kwargs: Any) -> bool:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        seen.append(
            {
                "axes_legends": [ax.get_legend() for ax in fig.axes],
                "legends": [legend.get_window_extent(renderer) for legend in fig.legends],
                "axes": [ax.get_tightbbox(renderer) for ax in fig.axes],
                "labels": [text.get_text() for legend in fig.legends for text in legend.get_texts()],
            }
        )
        return save_figure(fig, path, **kwargs)

    monkeypatch.setattr(core_plots, "save_figure", spy)
    paths = table3_plot.plot_curves(runs, ["5v3", "6v4"], tmp_path, window=20)
    assert [p.name for p in paths] == ["table3_MAR.png", "table3_MHR.png", "table3_MSR.png"]
    for figure in seen:
        assert figure["axes_legends"] == [None, None]  # no legend inside a panel
        (legend,) = figure["legends"]
        assert all(legend.y1 <= ax.y0 for ax in figure["axes"])  # the figure legend is below every panel
        assert figure["labels"] == [
            "MADDPG/MADDPG (paper), 2 seed(s)",
            f"MADDPG/MADDPG ({TEAM_ROWS['maddpg_tuned_ev_br'].config}), 2 seed(s)",
        ]
    first = [p.read_bytes() for p in paths]
    for p in paths:
        os.utime(p, (OLD, OLD))
    table3_plot.plot_curves(runs, ["5v3", "6v4"], tmp_path, window=20)
    assert [p.read_bytes() for p in paths] == first
    assert all(p.stat().st_mtime == OLD for p in paths)  # regenerated from the same data: not touched


def test_every_study_saves_its_figures_through_the_core_helper() -> None:
    package = Path(sb3_marl.experiments.__file__).parent
    direct = [
        str(path.relative_to(package))
        for path in package.rglob("*.py")
        if path.name != "plots.py" and ".savefig(" in path.read_text()
    ]
    assert direct == []
