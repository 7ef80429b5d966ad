"""
The training episodes of a warehouse run in blocks of :data:`~sb3_marl.experiments.warehouse.grid.CURVE_WINDOW`
episodes: the mean of each curve metric over episodes ``50k + 1 .. 50k + 50``.

A block's mean is the trailing moving average at the block's last episode, so the blocks give the paper's curves
(sampled every 50 episodes) and the windows the quality bars read (episodes 2951-3000, 4951-5000) exactly, from a
file of a few kB per run. ``episode_metrics.csv`` (one row per episode, MBs per run) is summarised into
``episode_blocks.csv`` beside it; a results folder keeps only the blocks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.metrics import read_episode_metrics
from sb3_marl.experiments.core.run_base import EPISODES_FILE
from sb3_marl.experiments.warehouse.grid import CURVE_WINDOW

#: The per-run file of block means.
BLOCKS_FILE = "episode_blocks.csv"
#: The column of a block's last episode (1-based).
EPISODE = "episode"
#: The metrics kept per block: the curves' and the bars'.
BLOCK_METRICS: tuple[str, ...] = ("D_ep", "arrival_rate", "reward_per_agent", "collisions_agv", "collisions_shelf")


def episode_blocks(frame: pd.DataFrame, window: int = CURVE_WINDOW) -> pd.DataFrame:
    """
    :param frame: the training episodes of one run, in the order they finished
    :param window: episodes per block (a last, shorter block is dropped)
    :return: one row per block: its last episode and the mean of each of :data:`BLOCK_METRICS` the frame has
    """
    n_blocks = len(frame) // window
    out = pd.DataFrame({EPISODE: window * np.arange(1, n_blocks + 1)})
    for metric in BLOCK_METRICS:
        if metric in frame:
            values = pd.to_numeric(frame[metric].iloc[: n_blocks * window], errors="coerce").to_numpy(dtype=float)
            out[metric] = values.reshape(n_blocks, window).mean(axis=1) if n_blocks else []
    return out


def load_blocks(run_dir: Path, window: int = CURVE_WINDOW) -> pd.DataFrame | None:
    """
    A run's blocks: summarised from ``episode_metrics.csv`` when it is there (and written to ``episode_blocks.csv``
    beside it, the file a results folder keeps), else read from ``episode_blocks.csv``.

    :param run_dir: a run folder
    :param window: episodes per block
    :return: its blocks (None: neither file)
    """
    episodes, path = run_dir / EPISODES_FILE, run_dir / BLOCKS_FILE
    if episodes.is_file():
        blocks = episode_blocks(read_episode_metrics(episodes), window)
        blocks.to_csv(path, index=False, float_format="%.6g")
        return blocks
    return pd.read_csv(path) if path.is_file() else None


def block_value(blocks: pd.DataFrame | None, metric: str, end: int) -> float | None:
    """
    :param blocks: a run's blocks (None: no training episodes)
    :param metric: a column
    :param end: the last episode of a block (a multiple of the block size)
    :return: the block's mean of ``metric`` (None if the run is shorter or the metric is missing)
    """
    if blocks is None or metric not in blocks:
        return None
    row = blocks.loc[blocks[EPISODE] == end, metric]
    return float(row.iloc[0]) if len(row) and np.isfinite(row.iloc[0]) else None
