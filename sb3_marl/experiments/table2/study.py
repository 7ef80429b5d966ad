"""
``python -m sb3_marl.experiments table2 --seeds K --jobs J [--algos ...] [--scenarios ...] [--timesteps N]
[--results results] [--eval-episodes 1000]``: run the Table 2 grid (finished runs are skipped) and aggregate it.

With ``--storage URL --study-name NAME`` the grid runs on Optuna (:mod:`sb3_marl.experiments.core.distributed`): the
command enqueues the grid (and runs nothing); ``... --worker [--workers N]`` drains the study (any number of such
processes, on any machines sharing ``--results``); ``... --aggregate-only`` then writes the table. ``--ray`` runs the
grid as Ray Tune trials instead (:mod:`sb3_marl.experiments.core.ray_backend`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_marl.cli.args import fail
from sb3_marl.experiments.core.distributed_cli import add_distributed_arguments, run_distributed
from sb3_marl.experiments.core.flags import GridFlags
from sb3_marl.experiments.core.grid import GridRow
from sb3_marl.experiments.core.runner import GridRunner
from sb3_marl.experiments.core.study import GridRuns, GridStudy
from sb3_marl.experiments.table2.grid import FLAGS, TABLE2, DefenseRunSpec
from sb3_marl.experiments.table2.plot import plot_curves
from sb3_marl.experiments.table2.report import render_markdown
from sb3_marl.experiments.table2.seeds_report import render_markdown as render_seeds


class Table2Study(GridStudy[DefenseRunSpec]):
    """the paper's Table 2: rule-based attackers vs learned defenders"""

    name = "table2"
    flags = FLAGS

    def missing_label(self, row: GridRow) -> str:
        """:return: the paper's name of the method"""
        return row.label

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        """The distributed backends' flags: on Optuna (``--storage``) or on Ray Tune (``--ray``)."""
        add_distributed_arguments(parser)

    def runner(self, args: argparse.Namespace) -> GridRunner:
        """:return: the local runner (``--save-freq`` is for the distributed runs)"""
        return GridRunner(args.results, jobs=args.jobs)

    def prepare(self, args: argparse.Namespace, specs: Sequence[DefenseRunSpec], runner: GridRunner) -> int | None:
        """With ``--storage``: enqueue the grid or drain it (``--worker``), and stop there."""
        return run_distributed(args, specs, self.grid) if args.storage is not None else None

    def execute(self, args: argparse.Namespace, specs: Sequence[DefenseRunSpec], runner: GridRunner) -> int:
        """:return: the failed runs, on Ray Tune with ``--ray`` (1 if the grid failed there), else on this machine"""
        if not args.ray:
            return super().execute(args, specs, runner)
        from sb3_marl.experiments.core.ray_backend import RayBackendError, run_grid

        try:
            run_grid(
                specs,
                args.results,
                self.grid,
                save_freq=args.save_freq,
                max_failures=args.max_failures,
                address=args.ray_address,
            )
        except RayBackendError as err:
            print(f"ray: {err}", file=sys.stderr)
            return 1
        return 0

    def run_dir(self, args: argparse.Namespace, runner: GridRunner, spec: DefenseRunSpec) -> Path:
        """:return: the run's folder (with ``--storage`` or ``--ray``: named by its grid point)"""
        if args.storage is None and not args.ray:
            return runner.run_dir(spec)
        from sb3_marl.experiments.core import distributed

        return distributed.run_dir(args.results, spec)

    def report(self, args: argparse.Namespace, grid: GridRuns[DefenseRunSpec]) -> str:
        """Write ``table2.md`` and ``table2_{MAR,MHR,MSR}.png``."""
        args.results.mkdir(parents=True, exist_ok=True)
        table = args.results / "table2.md"
        table.write_text(render_markdown(grid.results, args.scenarios, args.algos, grid.missing, pending=grid.pending))
        plots = plot_curves(grid.folders, args.scenarios, args.results, args.window)
        return f"wrote {table} ({len(grid.finished)}/{len(grid.specs)} runs) and {', '.join(str(p) for p in plots)}"


#: The flags of ``seeds``: Table 2's, by default ten seeds of ``maddpg_tuned``.
SEEDS_FLAGS = GridFlags(
    TABLE2,
    (10, "training seeds 0..K-1"),
    ("--algos", ("maddpg_tuned",), "rows (as in table2)"),
    window=True,
    aggregate="table2_seeds.md",
)


class Table2SeedsStudy(Table2Study):
    """
    Table 2 over training seeds: each seed's final evaluation, the spread, the share of seeds beating the paper

    ``python -m sb3_marl.experiments seeds --seeds 10 [--algos maddpg_tuned ...] [--scenarios ...] [--aggregate-only]``
    trains the seeds 0..K-1 of the rows that have no result yet (the runs are Table 2's, in the same folder, so a
    seed ``table2`` trained is not trained again) and writes ``table2_seeds.md``.
    """

    name = "seeds"
    flags = SEEDS_FLAGS
    parser: argparse.ArgumentParser | None = None

    def add_parser(self, sub: Any) -> argparse.ArgumentParser:
        """:return: the parser, kept for the checks of :meth:`run`"""
        self.parser = super().add_parser(sub)
        return self.parser

    def check(self, args: argparse.Namespace) -> str | None:
        """:return: what is wrong with the flags (one line), None if nothing"""
        for flag, value in (("--seeds", args.seeds), ("--eval-episodes", args.eval_episodes), ("--jobs", args.jobs)):
            if value < 1:
                return f"{flag} {value}: expected a number >= 1"
        if args.timesteps is not None and args.timesteps < 1:
            return f"--timesteps {args.timesteps}: expected agent-steps >= 1 (or no flag: the zoo config's budget)"
        if args.results.exists() and not args.results.is_dir():
            return f"--results {args.results}: not a folder; give the results folder (with runs/<row>_<scenario>_s<seed>/)"
        if args.aggregate_only and not args.results.is_dir():
            return f"--results {args.results}: no such folder; give the results folder that holds runs/<run>/result.json"
        return None

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status (2 on bad flags, with one line on stderr)"""
        problem = self.check(args)
        if problem is not None:
            fail(self.parser or argparse.ArgumentParser(prog=f"python -m sb3_marl.experiments {self.name}"), problem)
        return super().run(args)

    def report(self, args: argparse.Namespace, grid: GridRuns[DefenseRunSpec]) -> str:
        """Write ``table2_seeds.md``."""
        args.results.mkdir(parents=True, exist_ok=True)
        path = args.results / "table2_seeds.md"
        finished = [(spec, result) for spec, _, result in grid.finished]
        path.write_text(render_seeds(grid.specs, finished, grid.missing))
        return f"wrote {path} ({len(grid.finished)}/{len(grid.specs)} runs)"
