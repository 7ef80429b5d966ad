"""
A run's training episodes in blocks of consecutive episodes: the mean of each curve metric over episodes
``w k + 1 .. w k + w``, from a file of a few kB per run. ``episode_metrics.csv`` (one row per episode, MBs per run, not
committed) is summarised into ``episode_blocks.csv`` beside it whenever it is there; a results folder keeps only the
blocks. Each study names its window, its metrics and the column that places a block (the warehouse's curves count
episodes, the odor and defense curves agent-steps).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.metrics import read_episode_metrics
from sb3_marl.experiments.core.run_base import EPISODES_FILE

#: The per-run file of block means.
BLOCKS_FILE = "episode_blocks.csv"
#: The column of a block's last episode (1-based), for blocks placed by episodes.
EPISODE = "episode"
#: The column of the agent-steps when a block's last episode ended, for blocks placed by agent-steps.
TIMESTEPS = "timesteps"


def episode_blocks(frame: pd.DataFrame, window: int, metrics: Sequence[str], index: str = EPISODE) -> pd.DataFrame:
    """
    :param frame: the training episodes of one run, in the order they finished
    :param window: episodes per block (a last, shorter block is dropped)
    :param metrics: the columns averaged per block (those the frame lacks are left out)
    :param index: :data:`EPISODE` (a block's last episode) or :data:`TIMESTEPS` (the agent-steps when it ended)
    :return: one row per block: its place and the mean of each metric
    """
    n_blocks = len(frame) // window
    if index == EPISODE:
        out = pd.DataFrame({EPISODE: window * np.arange(1, n_blocks + 1)})
    else:
        out = pd.DataFrame({TIMESTEPS: frame[TIMESTEPS].to_numpy()[window - 1 : n_blocks * window : window]})
    for metric in metrics:
        if metric in frame:
            values = pd.to_numeric(frame[metric].iloc[: n_blocks * window], errors="coerce").to_numpy(dtype=float)
            out[metric] = values.reshape(n_blocks, window).mean(axis=1) if n_blocks else []
    return out


def load_blocks(run_dir: Path, window: int, metrics: Sequence[str], index: str = EPISODE) -> pd.DataFrame | None:
    """
    A run's blocks: summarised from ``episode_metrics.csv`` when it is there (and written to ``episode_blocks.csv``
    beside it), else read from ``episode_blocks.csv``.

    :param run_dir: a run folder
    :param window: episodes per block
    :param metrics: the columns averaged per block
    :param index: the column that places a block (:func:`episode_blocks`)
    :return: its blocks (None: neither file)
    """
    episodes, path = Path(run_dir) / EPISODES_FILE, Path(run_dir) / BLOCKS_FILE
    if episodes.is_file():
        blocks = episode_blocks(read_episode_metrics(episodes), window, metrics, index)
        blocks.to_csv(path, index=False, float_format="%.6g")
        return blocks
    return pd.read_csv(path) if path.is_file() else None
