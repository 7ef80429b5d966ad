"""The flags the grid studies share (:class:`GridFlags`) and the small ones some of them add."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core.grid import TRAINING_WINDOW, Grid


def add_jobs(p: Any) -> None:
    """``--jobs``: runs at once."""
    p.add_argument("--jobs", type=int, default=1, help="runs at once (one subprocess each)")


def add_save_freq(p: Any, help: str = "checkpoint every n agent-steps (a killed run resumes)", default: int = -1) -> None:
    """``--save-freq``: a run's checkpoints (default: none)."""
    p.add_argument("--save-freq", type=int, default=default, help=help)


def add_aggregate_only(p: Any, what: str) -> None:
    """``--aggregate-only``: rebuild ``what`` from the finished runs, run nothing."""
    p.add_argument("--aggregate-only", action="store_true", help=f"run nothing; only rebuild {what}")


def save_freq_args(args: argparse.Namespace) -> list[str]:
    """:return: the runs' ``--save-freq`` flag when checkpoints are asked for"""
    return ["--save-freq", str(args.save_freq)] if args.save_freq > 0 else []


@dataclass(frozen=True)
class GridFlags:
    """
    The flags every grid study has, with the study's defaults and words, in this order in ``--help``: ``--seeds``,
    ``--jobs``, the methods, the scenarios (``--<grid.scenario_word>s``), the budget, ``--results``,
    ``--eval-episodes``, ``--window``, ``--save-freq`` and ``--aggregate-only``.

    :param grid: the study's grid (the choices of the methods and the scenarios)
    :param seeds: default and help of ``--seeds`` (seeds 0..K-1)
    :param names: the flag naming the methods (``--algos``, ``--methods``), its default and its help
    :param budget: the flag of a run's budget (``--timesteps``, ``--episodes``) and its help
    :param results_help: help of ``--results``
    :param eval_episodes: default and help of ``--eval-episodes``
    :param window: add ``--window`` (training episodes of the paper's evaluation)
    :param jobs: add ``--jobs`` after ``--seeds``
    :param save_freq: add ``--save-freq`` (the runs' checkpoints)
    :param aggregate: what ``--aggregate-only`` rebuilds (None: the study adds that flag itself, or has none)
    """

    grid: Grid[Any]
    seeds: tuple[int, str]
    names: tuple[str, Sequence[str], str]
    budget: tuple[str, str] = ("--timesteps", "agent-steps per run (default: the zoo config's)")
    results_help: str = "results folder"
    eval_episodes: tuple[int, str] = (1000, "episodes of the deterministic evaluation")
    window: bool = False
    jobs: bool = True
    save_freq: bool = False
    aggregate: str | None = None

    def add_to(self, p: argparse.ArgumentParser) -> None:
        """Add the flags to a study's parser."""
        p.add_argument("--seeds", type=int, default=self.seeds[0], help=self.seeds[1])
        if self.jobs:
            add_jobs(p)
        flag, default, help = self.names
        p.add_argument(flag, nargs="+", default=list(default), choices=[*self.grid.rows, *self.grid.also_known], help=help)
        scenarios, words = list(self.grid.scenarios), f"{self.grid.scenario_word}s"
        p.add_argument(f"--{words}", nargs="+", default=scenarios, choices=scenarios, help=words)
        p.add_argument(self.budget[0], type=int, default=None, help=self.budget[1])
        p.add_argument("--results", type=Path, default=Path("results"), help=self.results_help)
        p.add_argument("--eval-episodes", type=int, default=self.eval_episodes[0], help=self.eval_episodes[1])
        if self.window:
            p.add_argument("--window", type=int, default=TRAINING_WINDOW, help="training episodes of the paper's evaluation")
        if self.save_freq:
            add_save_freq(p)
        if self.aggregate is not None:
            add_aggregate_only(p, self.aggregate)

    def read(self, args: argparse.Namespace) -> tuple[list[str], list[str], int | None]:
        """:return: the parsed methods, scenarios and budget"""
        dest = self.names[0].removeprefix("--").replace("-", "_")
        budget = self.budget[0].removeprefix("--").replace("-", "_")
        return getattr(args, dest), getattr(args, f"{self.grid.scenario_word}s"), getattr(args, budget)
