"""Table 2's training curves: ``table2_<metric>.png``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sb3_marl.experiments.core.grid import TRAINING_WINDOW, GridRow, RunSpec
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.plots import finish_figure, label_axes, load_frames, plot_mean_curves, pyplot
from sb3_marl.experiments.table2.grid import GRID
from sb3_marl.experiments.table2.stats import metric_label, scale


def _label(row: GridRow, seeds: int) -> str:
    config = "" if row.config == "paper" else f" ({row.config})"
    return f"{row.label}{config}, {seeds} seed(s)"


def plot_curves(
    runs: Sequence[tuple[RunSpec, Path]],
    scenarios: Sequence[str],
    out_dir: Path,
    window: int = TRAINING_WINDOW,
) -> list[Path]:
    """
    ``table2_<metric>.png``: the moving average over ``window`` training episodes against agent-steps, mean over seeds,
    one line per method, one subplot per scenario.

    :param runs: finished runs and their folders
    :param scenarios: scenarios (subplots)
    :param out_dir: where the PNGs go
    :param window: episodes of the moving average
    :return: the PNG paths
    """
    plt = pyplot()
    frames = load_frames(runs)
    paths = []
    for metric in TABLE_METRICS:
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), 4.0), squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            plot_mean_curves(
                ax,
                frames,
                GRID,
                scenario,
                metric,
                window,
                scale(metric),
                _label,
            )
            label_axes(ax, scenario, "agent-steps", metric_label(metric), 8)
        title = f"{metric}: moving average over {window} training episodes\nmean over seeds"
        paths.append(finish_figure(fig, title, Path(out_dir) / f"table2_{metric}.png"))
    return paths
