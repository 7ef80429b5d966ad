"""Reading ``episode_metrics.csv``: the paper's last-1000-episodes numbers and moving-average training curves."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.grid import TRAINING_WINDOW

#: The metrics of Table 2 (MHR and MSR are fractions here; the table prints them in %).
TABLE_METRICS: tuple[str, ...] = ("MAR", "MHR", "MSR")


def read_episode_metrics(path: str | Path) -> pd.DataFrame:
    """
    :param path: an ``episode_metrics.csv`` written by :class:`~sb3_marl.experiments.core.callbacks.EpisodeMetricsLogger`
    :return: its rows, in the order the episodes finished
    """
    return pd.read_csv(path)


def last_window_summary(
    frame: pd.DataFrame, window: int = TRAINING_WINDOW, keys: Sequence[str] = TABLE_METRICS
) -> dict[str, Any]:
    """
    The paper's evaluation: the mean of each metric over the last ``window`` training episodes.

    :param frame: the training episodes (:func:`read_episode_metrics`)
    :param window: number of final episodes
    :param keys: metric columns
    :return: the means, the episode counts, and ``complete`` (False when the run had fewer than ``window`` episodes,
        in which case the means are over all of them)
    """
    tail = frame.tail(window)
    out: dict[str, Any] = {
        "window": int(window),
        "episodes_total": len(frame),
        "episodes_used": len(tail),
        "complete": len(frame) >= window,
        "first_timestep": int(tail["timesteps"].iloc[0]) if len(tail) else None,
        "last_timestep": int(tail["timesteps"].iloc[-1]) if len(tail) else None,
    }
    if not out["complete"]:
        out["note"] = f"the run had only {len(frame)} training episodes (< {window}): the means are over all of them"
    for key in keys:
        values = pd.to_numeric(tail[key], errors="coerce") if key in tail else pd.Series(dtype=float)
        out[key] = float(values.mean()) if values.notna().any() else None
    return out


def moving_average(frame: pd.DataFrame, key: str, window: int = TRAINING_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """
    :param frame: the training episodes of one run
    :param key: the metric
    :param window: episodes of the trailing moving average (shorter at the start)
    :return: the distinct agent-step counts at which episodes ended (increasing) and the moving average after the
        last episode that ended there (env copies often end their episodes at the same step)
    """
    values = pd.to_numeric(frame[key], errors="coerce")
    smooth = values.rolling(window, min_periods=1).mean()
    last = pd.DataFrame({"x": frame["timesteps"].to_numpy(dtype=float), "y": smooth.to_numpy(dtype=float)})
    last = last.groupby("x", sort=True).last()
    return last.index.to_numpy(dtype=float), last["y"].to_numpy(dtype=float)


def mean_curve(curves: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """
    Average curves over seeds on a common grid of agent-steps (up to the shortest run).

    :param curves: ``(steps, values)`` per seed
    :param points: grid points
    :return: the grid and the mean of the seeds' interpolated curves (empty arrays if there is no data)
    """
    curves = [(x, y) for x, y in curves if len(x)]
    if not curves:
        return np.array([]), np.array([])
    start = max(float(x[0]) for x, _ in curves)
    stop = min(float(x[-1]) for x, _ in curves)
    grid = np.linspace(start, max(stop, start), points)
    return grid, np.mean([np.interp(grid, x, y) for x, y in curves], axis=0)
