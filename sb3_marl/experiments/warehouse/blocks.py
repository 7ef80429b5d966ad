"""
The training episodes of a warehouse run in blocks of :data:`~sb3_marl.experiments.warehouse.grid.CURVE_WINDOW`
episodes: the mean of each curve metric over episodes ``50k + 1 .. 50k + 50``.

A block's mean is the trailing moving average at the block's last episode, so the blocks give the paper's curves
(sampled every 50 episodes) and the windows the quality bars read (episodes 2951-3000, 4951-5000) exactly, from a
file of a few kB per run (:mod:`sb3_marl.experiments.core.blocks`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sb3_marl.experiments.core import blocks as core_blocks
from sb3_marl.experiments.core.blocks import BLOCKS_FILE, EPISODE
from sb3_marl.experiments.warehouse.grid import CURVE_WINDOW

__all__ = ["BLOCKS_FILE", "BLOCK_METRICS", "EPISODE", "block_value", "episode_blocks", "load_blocks"]

#: The metrics kept per block: the curves' and the bars'.
BLOCK_METRICS: tuple[str, ...] = ("D_ep", "arrival_rate", "reward_per_agent", "collisions_agv", "collisions_shelf")


def episode_blocks(frame: pd.DataFrame, window: int = CURVE_WINDOW) -> pd.DataFrame:
    """
    :param frame: the training episodes of one run, in the order they finished
    :param window: episodes per block (a last, shorter block is dropped)
    :return: one row per block: its last episode and the mean of each of :data:`BLOCK_METRICS` the frame has
    """
    return core_blocks.episode_blocks(frame, window, BLOCK_METRICS)


def load_blocks(run_dir: Path, window: int = CURVE_WINDOW) -> pd.DataFrame | None:
    """
    :param run_dir: a run folder
    :param window: episodes per block
    :return: its blocks (:func:`sb3_marl.experiments.core.blocks.load_blocks`; None: no training episodes)
    """
    return core_blocks.load_blocks(run_dir, window, BLOCK_METRICS)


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
