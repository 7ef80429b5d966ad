"""
The template of a study: a subcommand of ``python -m sb3_marl.experiments`` (:class:`Study`), and for the studies
that train a grid (:class:`GridStudy`) the four parts a study defines, the grid, the run, the aggregation and the
report, around one loop: run the runs not finished yet, then aggregate the finished ones.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Generic

from sb3_marl.experiments.core.flags import GridFlags, save_freq_args
from sb3_marl.experiments.core.grid import Grid, GridRow, SpecT
from sb3_marl.experiments.core.runner import GridRunner, RunOutcome, describe, read_result, training_mhr


class Study:
    """
    A subcommand of ``python -m sb3_marl.experiments``: its :attr:`name`, its flags and what it does. The first line of
    a study's docstring is its line in ``python -m sb3_marl.experiments --help``.
    """

    #: The subcommand.
    name: ClassVar[str]

    @property
    def help(self) -> str:
        """The study's line in ``python -m sb3_marl.experiments --help``: the first line of its docstring."""
        return (type(self).__doc__ or "").strip().splitlines()[0]

    def add_parser(self, sub: Any) -> argparse.ArgumentParser:
        """
        :param sub: the subparsers of ``python -m sb3_marl.experiments``
        :return: this study's parser
        """
        parser = sub.add_parser(self.name, help=self.help)
        self.add_arguments(parser)
        return parser

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Add the study's flags."""
        raise NotImplementedError

    def run(self, args: argparse.Namespace) -> int:
        """
        :param args: the parsed flags
        :return: exit status
        """
        raise NotImplementedError


@dataclass
class GridRuns(Generic[SpecT]):
    """
    A grid after running: what :meth:`GridStudy.report` aggregates.

    :param specs: the grid's runs
    :param finished: the finished ones: spec, run folder, ``result.json``
    :param missing: the rows not run (their ``--algo`` is not registered)
    """

    specs: list[SpecT]
    finished: list[tuple[SpecT, Path, dict[str, Any]]]
    missing: list[str]

    @property
    def results(self) -> list[dict[str, Any]]:
        """The finished runs' ``result.json``."""
        return [result for _, _, result in self.finished]

    @property
    def folders(self) -> list[tuple[SpecT, Path]]:
        """The finished runs and their folders."""
        return [(spec, folder) for spec, folder, _ in self.finished]

    @property
    def pending(self) -> int:
        """Runs of the grid without a result."""
        return len(self.specs) - len(self.finished)


def missing_line(row: GridRow, label: str) -> str:
    """:return: the warning for a row whose ``--algo`` is not registered"""
    return f"warning: {label} needs --algo {row.algo}, which is not registered: not run"


class GridStudy(Study, Generic[SpecT]):
    """
    A study that trains a grid. A study defines:

    - the grid: :attr:`flags` (with its :class:`~sb3_marl.experiments.core.grid.Grid`) and, when the flags ask for
      more than ``grid.build``, :meth:`build`;
    - the run: :meth:`runner` and :meth:`detail` (and :meth:`prepare` / :meth:`execute` when running is more than the
      runner's loop);
    - the aggregation and the report: :meth:`report`, over the finished runs.

    :meth:`run` is the loop: warn about rows that cannot run, run the unfinished runs (unless ``--aggregate-only``),
    report the finished ones, and exit 1 if a run failed (130 if interrupted).
    """

    #: The grid's flags (and the grid).
    flags: ClassVar[GridFlags]
    #: The results subfolder of the runs (``<results>/<runs_under>/runs/<run>``).
    runs_under: ClassVar[str] = ""

    @property
    def grid(self) -> Grid[SpecT]:
        """The study's grid."""
        return self.flags.grid

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The grid's flags, then the study's own (:meth:`add_options`)."""
        self.flags.add_to(parser)
        self.add_options(parser)

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        """Add the study's flags after the grid's (none by default)."""

    def build(self, args: argparse.Namespace) -> tuple[list[SpecT], list[str]]:
        """:return: the runs the flags ask for, and the rows left out because their ``--algo`` is not registered"""
        from sb3_marl.registry import ALGOS

        names, scenarios, budget = self.flags.read(args)
        window = getattr(args, "window", None)
        return self.grid.build(names, scenarios, range(args.seeds), set(ALGOS), budget, args.eval_episodes, window)

    def missing_label(self, row: GridRow) -> str:
        """:return: how the warning about a row that cannot run names it"""
        return row.name

    def detail(self, result: dict[str, Any]) -> str:
        """:return: what the progress line of a finished run says of its ``result.json`` (default: the training MHR)"""
        return training_mhr(result)

    def describe(self, outcome: RunOutcome, run_dir: Path) -> str:
        """:return: the one-line account of a finished run"""
        return describe(outcome, run_dir, self.detail)

    def runner(self, args: argparse.Namespace) -> GridRunner:
        """:return: the runner of the grid's runs"""
        return GridRunner(
            args.results / self.runs_under, jobs=args.jobs, describe_run=self.describe, extra_args=save_freq_args(args)
        )

    def prepare(self, args: argparse.Namespace, specs: Sequence[SpecT], runner: GridRunner) -> int | None:
        """Before running: an exit status to stop with (nothing run, nothing reported), or None to go on."""
        return None

    def execute(self, args: argparse.Namespace, specs: Sequence[SpecT], runner: GridRunner) -> int:
        """
        Run the grid.

        :return: the number of runs that failed
        :raises KeyboardInterrupt: when interrupted (the running runs are stopped)
        """
        return sum(outcome.status == "failed" for outcome in runner.run(specs))

    def run_dir(self, args: argparse.Namespace, runner: GridRunner, spec: SpecT) -> Path:
        """:return: the folder of a run"""
        return runner.run_dir(spec)

    def report(self, args: argparse.Namespace, grid: GridRuns[SpecT]) -> str:
        """
        Aggregate the finished runs and write the study's report and figures.

        :param args: the parsed flags
        :param grid: the grid's runs, the finished ones and the rows not run
        :return: the line that says what was written
        """
        raise NotImplementedError

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status (1 if a run failed, 130 if interrupted)"""
        specs, missing = self.build(args)
        for name in missing:
            print(missing_line(self.grid.rows[name], self.missing_label(self.grid.rows[name])), flush=True)
        runner = self.runner(args)
        failed = 0
        if not args.aggregate_only:
            stop = self.prepare(args, specs, runner)
            if stop is not None:
                return stop
            try:
                failed = self.execute(args, specs, runner)
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                return 130
        grid = GridRuns(list(specs), [], list(missing))
        for spec in specs:
            run_dir = self.run_dir(args, runner, spec)
            result = read_result(run_dir)
            if result is not None:
                grid.finished.append((spec, run_dir, result))
        print(self.report(args, grid), flush=True)
        if failed:
            print(f"{failed} run(s) failed; their logs are in {runner.results / 'runs'}/<run>/run.log", file=sys.stderr)
        return 1 if failed else 0
