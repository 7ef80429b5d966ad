"""The odor grid's training curves: ``<prefix>_curves.png``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sb3_marl.experiments.core.grid import GridRow, RunSpec
from sb3_marl.experiments.core.plots import finish_figure, label_axes, load_frames, plot_mean_curves, pyplot
from sb3_marl.experiments.osl.grid import CURVE_WINDOW, OSL_GRID


def _label(row: GridRow, seeds: int) -> str:
    return f"{row.label} ({seeds} seed(s))"


def plot_curves(runs: Sequence[tuple[RunSpec, Path]], conditions: Sequence[str], out: Path, prefix: str = "osl") -> list[Path]:
    """
    ``<prefix>_curves.png``: success rate and episode length of the training episodes (moving average over
    :data:`CURVE_WINDOW` episodes, mean over seeds) against agent-steps; one column per condition, one line per method
    (the paper's "iterative process for each algorithm").

    :param runs: finished learned runs and their folders
    :param conditions: columns
    :param out: the PNG path's folder
    :param prefix: file name prefix
    :return: the PNG paths (none without data)
    """
    frames = [(spec, frame) for spec, frame in load_frames(runs) if spec.scenario in conditions]
    if not frames:
        return []
    plt = pyplot()
    shown = [c for c in conditions if any(spec.scenario == c for spec, _ in frames)]
    metrics = (("success", "success rate (%)", 100.0), ("steps", "search steps", 1.0))
    fig, axes = plt.subplots(len(metrics), len(shown), figsize=(4.5 * len(shown), 3.2 * len(metrics)), squeeze=False)
    for j, condition in enumerate(shown):
        for i, (metric, ylabel, factor) in enumerate(metrics):
            ax = axes[i][j]
            plot_mean_curves(ax, frames, OSL_GRID, condition, metric, CURVE_WINDOW, factor, _label)
            label_axes(ax, condition, "agent-steps", ylabel, 7)
    title = f"training episodes, moving average over {CURVE_WINDOW}, mean over seeds"
    return [finish_figure(fig, title, Path(out) / f"{prefix}_curves.png", dpi=90)]
