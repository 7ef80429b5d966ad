"""
Table 3's training curves, ``table3_<metric>.png``: one panel per scenario and one figure legend below the panels
(a row keeps its colour and line style in every panel), so that no legend covers the data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core.grid import TRAINING_WINDOW, GridRow, RunSpec
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.plots import finish_figure, label_axes, load_frames, plot_mean_curves, pyplot
from sb3_marl.experiments.table2.stats import metric_label, scale
from sb3_marl.experiments.table3.rows import TEAM_ROWS

#: Line styles cycled after the ten colours of matplotlib's default cycle.
LINE_STYLES: tuple[str, ...] = ("-", "--", "-.", ":")
#: Columns of the figure legend, and the height of one of its lines (inches).
LEGEND_COLUMNS = 2
LEGEND_LINE_INCHES = 0.17


def row_styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """:return: row name -> the colour and line style of its lines (the k-th row shown: colour k mod 10)"""
    return {
        name: {"color": f"C{k % 10}", "linestyle": LINE_STYLES[(k // 10) % len(LINE_STYLES)]} for k, name in enumerate(names)
    }


def legend_label(row: GridRow, seeds: Mapping[str, int]) -> str:
    """:return: the row's legend entry, with its seeds per scenario when they differ"""
    counts = set(seeds.values())
    if len(counts) == 1:
        seeds_text = f"{counts.pop()} seed(s)"
    else:
        seeds_text = "seeds " + ", ".join(f"{scenario}: {n}" for scenario, n in seeds.items())
    return f"{row.label}/{row.label} ({row.config}), {seeds_text}"


def plot_curves(
    runs: Sequence[tuple[RunSpec, Path]], scenarios: Sequence[str], out_dir: Path, window: int = TRAINING_WINDOW
) -> list[Path]:
    """
    ``table3_<metric>.png``: moving averages of the team runs' training episodes against defender agent-steps, mean
    over seeds, one line per method, one subplot per scenario.

    :return: the PNG paths
    """
    plt = pyplot()
    frames = load_frames(runs)
    shown = [name for name in TEAM_ROWS if any(spec.row.name == name for spec, _ in frames)]
    styles = row_styles(shown)
    rows = {name: TEAM_ROWS[name] for name in shown}
    legend_lines = math.ceil(len(shown) / LEGEND_COLUMNS)
    legend_height = LEGEND_LINE_INCHES * legend_lines + (0.2 if shown else 0.0)
    paths = []
    for metric in TABLE_METRICS:
        height = 4.0 + legend_height
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), height), squeeze=False)
        handles: dict[str, Any] = {}
        seeds: dict[str, dict[str, int]] = {}
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            drawn = plot_mean_curves(
                ax, frames, rows, scenario, metric, window, scale(metric), style=lambda row: styles[row.name]
            )
            for name, (line, n) in drawn.items():
                handles.setdefault(name, line)
                seeds.setdefault(name, {})[scenario] = n
            label_axes(ax, f"{scenario}, learned attackers", "defender agent-steps", metric_label(metric))
        order = [name for name in shown if name in handles]
        if order:
            fig.legend(
                [handles[name] for name in order],
                [legend_label(TEAM_ROWS[name], seeds[name]) for name in order],
                loc="lower center",
                ncol=LEGEND_COLUMNS,
                fontsize=8,
                frameon=False,
            )
        title = f"{metric}: moving average over {window} training episodes, mean over seeds"
        rect = (0.0, legend_height / height, 1.0, 1.0)  # the panels above the legend
        paths.append(finish_figure(fig, title, Path(out_dir) / f"table3_{metric}.png", rect=rect))
    return paths
