"""
The odor grid's training curves: ``<prefix>_curves.png``, from each run's ``episode_metrics.csv`` or, for the large
rooms, from its blocks (``episode_blocks.csv``: the means of :data:`CURVE_WINDOW` consecutive training episodes,
a few kB that a results folder keeps, written from ``episode_metrics.csv`` whenever that file is there).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_marl.experiments.core import blocks as core_blocks
from sb3_marl.experiments.core.blocks import TIMESTEPS
from sb3_marl.experiments.core.grid import GridRow, RunSpec
from sb3_marl.experiments.core.plots import finish_figure, label_axes, load_frames, plot_mean_curves, pyplot
from sb3_marl.experiments.osl.grid import CURVE_WINDOW, OSL_GRID

#: The curves: metric, y label, factor.
CURVE_METRICS: tuple[tuple[str, str, float], ...] = (("success", "success rate (%)", 100.0), ("steps", "search steps", 1.0))


def _label(row: GridRow, seeds: int) -> str:
    return f"{row.label} ({seeds} seed(s))"


def load_blocks(run_dir: Path, window: int = CURVE_WINDOW) -> pd.DataFrame | None:
    """
    :param run_dir: a run folder
    :param window: episodes per block
    :return: its blocks placed by agent-steps (:func:`sb3_marl.experiments.core.blocks.load_blocks`; None: no file)
    """
    return core_blocks.load_blocks(run_dir, window, [metric for metric, _, _ in CURVE_METRICS], TIMESTEPS)


def plot_curves(
    runs: Sequence[tuple[RunSpec, Path]], conditions: Sequence[str], out: Path, prefix: str = "osl", blocks: bool = False
) -> list[Path]:
    """
    ``<prefix>_curves.png``: success rate and episode length of the training episodes (moving average over
    :data:`CURVE_WINDOW` episodes, or their blocks, mean over seeds) against agent-steps; one column per condition, one
    line per method (the paper's "iterative process for each algorithm").

    :param runs: finished learned runs and their folders
    :param conditions: columns
    :param out: the PNG path's folder
    :param prefix: file name prefix
    :param blocks: draw the runs' blocks (:func:`load_blocks`) instead of the moving average of their episodes
    :return: the PNG paths (none without data)
    """
    frames: list[tuple[RunSpec, Any]]
    if blocks:
        loaded = [(spec, load_blocks(folder)) for spec, folder in runs if spec.scenario in conditions]
        frames = [(spec, frame) for spec, frame in loaded if frame is not None]
    else:
        frames = [(spec, frame) for spec, frame in load_frames(runs) if spec.scenario in conditions]
    if not frames:
        return []
    plt = pyplot()
    shown = [c for c in conditions if any(spec.scenario == c for spec, _ in frames)]
    n_cols = min(3, len(shown)) if blocks else len(shown)
    n_rows = -(-len(shown) // n_cols)
    metrics = CURVE_METRICS
    size = (4.5 * n_cols, 3.2 * len(metrics) * n_rows)
    fig, axes = plt.subplots(len(metrics) * n_rows, n_cols, figsize=size, squeeze=False)
    window = 1 if blocks else CURVE_WINDOW  # a block is already the mean of CURVE_WINDOW episodes
    for j, condition in enumerate(shown):
        for i, (metric, ylabel, factor) in enumerate(metrics):
            ax = axes[(j // n_cols) * len(metrics) + i][j % n_cols]
            plot_mean_curves(ax, frames, OSL_GRID, condition, metric, window, factor, _label)
            label_axes(ax, condition, "agent-steps", ylabel, 7)
    for k in range(len(shown), n_rows * n_cols):
        for i in range(len(metrics)):
            axes[(k // n_cols) * len(metrics) + i][k % n_cols].set_visible(False)
    how = f"means of blocks of {CURVE_WINDOW}" if blocks else f"moving average over {CURVE_WINDOW}"
    title = f"training episodes, {how}, mean over seeds"
    return [finish_figure(fig, title, Path(out) / f"{prefix}_curves.png", dpi=90)]
