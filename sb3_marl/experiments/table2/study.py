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

from sb3_marl.experiments.core.distributed_cli import add_distributed_arguments, run_distributed
from sb3_marl.experiments.core.grid import GridRow
from sb3_marl.experiments.core.runner import GridRunner
from sb3_marl.experiments.core.study import GridRuns, GridStudy
from sb3_marl.experiments.table2.grid import FLAGS, DefenseRunSpec
from sb3_marl.experiments.table2.plot import plot_curves
from sb3_marl.experiments.table2.report import render_markdown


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
