"""A callback that logs every finished copy episode's env metrics during training."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from stable_baselines3.common.callbacks import BaseCallback

#: Metric columns written by default (missing metrics are written as empty cells).
METRIC_KEYS: tuple[str, ...] = ("MHR", "MSR", "MAR", "MAR_defenders", "MAR_attackers", "hits", "captures")

#: Columns before the metrics.
BASE_COLUMNS: tuple[str, ...] = ("timesteps", "copy", "r", "l")


class EpisodeMetricsLogger(BaseCallback):
    """
    Write one CSV row per finished copy episode: the model's ``num_timesteps`` (agent-steps) when it ended, the
    copy, the copy's mean return and length, and the env's metrics (``info["episode"]["metrics"]``).

    The multi-agent VecEnv puts ``info["episode"]`` in the first slot of a copy only, so every ``episode`` found in
    ``infos`` is one copy episode.

    :param path: the CSV file (overwritten at the start of training)
    :param metric_keys: metric columns
    :param resume: the run resumes from a checkpoint: keep the file's rows up to the model's ``num_timesteps`` (the
        rows after it belong to the lost part of the run) and append
    :param verbose: SB3 verbosity
    """

    def __init__(
        self, path: str | Path, metric_keys: Sequence[str] = METRIC_KEYS, resume: bool = False, verbose: int = 0
    ) -> None:
        super().__init__(verbose)
        self.path = Path(path)
        self.resume = resume
        self.metric_keys = tuple(metric_keys)
        self.n_episodes = 0
        self._file: TextIO | None = None
        self._writer: Any = None

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        kept: list[list[str]] = []
        if self.resume and self.path.is_file():
            with self.path.open(newline="") as file:
                rows = list(csv.reader(file))
            kept = [row for row in rows[1:] if row and row[0].isdigit() and int(row[0]) <= self.num_timesteps]
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow([*BASE_COLUMNS, *self.metric_keys])
        self._writer.writerows(kept)

    def _on_step(self) -> bool:
        if self._writer is None:
            return True
        for info in self.locals.get("infos") or ():
            episode = info.get("episode")
            if episode is None:
                continue
            metrics = episode.get("metrics") or {}
            values = [metrics.get(key, "") for key in self.metric_keys]
            self._writer.writerow(
                [self.num_timesteps, episode.get("copy", ""), episode.get("r", ""), episode.get("l", ""), *values]
            )
            self.n_episodes += 1
        return True

    def _on_rollout_end(self) -> None:
        if self._file is not None:
            self._file.flush()

    def _on_training_end(self) -> None:
        # rl-zoo3's ``learn`` calls the first callback's ``on_training_end`` a second time: closing twice is a no-op
        if self._file is not None:
            self._file.close()
        self._file = None
        self._writer = None
