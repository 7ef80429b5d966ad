"""
Figures of the studies: written byte-stable, and only when their bytes change, so that regenerating a figure whose
data did not change leaves the file (and the repository's history) alone.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import GridRow, RunSpec
from sb3_marl.experiments.core.metrics import mean_curve, moving_average, read_episode_metrics
from sb3_marl.experiments.core.run_base import EPISODES_FILE

#: Per format, the ``savefig`` metadata that would make the bytes depend on the matplotlib version or the time (SVG
#: ids are made stable with the ``svg.hashsalt`` setting, see :func:`save_figure`).
STABLE_METADATA: dict[str, dict[str, Any]] = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
    "eps": {"Creator": None},
    "ps": {"Creator": None},
}


def pyplot() -> Any:
    """:return: ``matplotlib.pyplot`` on the Agg backend (no display needed)"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path, **savefig_kwargs: Any) -> bool:
    """
    Render ``fig`` without the metadata that changes between runs, write it to ``path`` only if the file's bytes
    differ, and close it.

    :param fig: a matplotlib figure
    :param path: the file (its suffix is the format)
    :param savefig_kwargs: more ``savefig`` arguments (``dpi``, ``bbox_inches``, ...)
    :return: whether the file was written
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    buffer = io.BytesIO()
    plt = pyplot()
    try:
        with plt.rc_context({"svg.hashsalt": "sb3_marl"}):  # SVG clip-path ids: from the content, not random
            fig.savefig(buffer, format=fmt, metadata=STABLE_METADATA.get(fmt), **savefig_kwargs)
    finally:
        plt.close(fig)
    data = buffer.getvalue()
    if path.is_file() and path.read_bytes() == data:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return True


def finish_figure(fig: Any, title: str, path: Path, dpi: int = 100, rect: tuple[float, ...] | None = None) -> Path:
    """
    Title a figure, lay it out (within ``rect``, a figure fraction) and save it with :func:`save_figure`.

    :return: ``path``
    """
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=rect)
    save_figure(fig, path, dpi=dpi)
    return Path(path)


def label_axes(ax: Any, title: str, xlabel: str, ylabel: str, legend_size: float | None = None) -> None:
    """Title, axis labels and a light grid on a panel, and its legend (of ``legend_size``) if it has labelled lines."""
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend_size is not None and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=legend_size)


def load_frames(runs: Iterable[tuple[RunSpec, Path]]) -> list[tuple[RunSpec, Any]]:
    """:return: (spec, training episodes) of the runs that have an ``episode_metrics.csv``"""
    return [(spec, read_episode_metrics(d / EPISODES_FILE)) for spec, d in runs if (d / EPISODES_FILE).is_file()]


def plot_mean_curves(
    ax: Any,
    frames: Sequence[tuple[RunSpec, Any]],
    rows: Mapping[str, GridRow],
    scenario: str,
    metric: str,
    window: int,
    factor: float,
    label: Callable[[GridRow, int], str] | None = None,
    style: Callable[[GridRow], Mapping[str, Any]] | None = None,
) -> dict[str, tuple[Any, int]]:
    """
    One line per row on ``ax``: the moving average of ``metric`` over ``window`` training episodes against
    agent-steps, mean over the row's seeds in ``scenario``.

    :param ax: the panel
    :param frames: (spec, training episodes) of the finished runs
    :param rows: the rows, in legend order
    :param scenario: the panel's scenario
    :param metric: a column of the episodes
    :param window: episodes of the moving average
    :param factor: multiplies the values (100 for rates in %)
    :param label: ``(row, seeds) -> legend label`` of the panel's legend (None: no label)
    :param style: ``row -> plot kwargs`` (color, linestyle; None: matplotlib's cycle)
    :return: row name -> (its line, its seeds), for the rows with data
    """
    drawn: dict[str, tuple[Any, int]] = {}
    for name, row in rows.items():
        curves = [
            moving_average(frame, metric, window)
            for spec, frame in frames
            if spec.scenario == scenario and spec.row.name == name and metric in frame
        ]
        x, y = mean_curve(curves)
        if len(x):
            kwargs = dict(style(row)) if style is not None else {}
            if label is not None:
                kwargs["label"] = label(row, len(curves))
            (line,) = ax.plot(x, np.asarray(y) * factor, **kwargs)
            drawn[name] = (line, len(curves))
    return drawn
