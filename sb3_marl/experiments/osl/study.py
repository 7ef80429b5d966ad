"""
``python -m sb3_marl.experiments osl --seeds K --jobs J [--algos ppo ppo_av ppo_w avwppo dqn surge_cast chemotaxis
random] [--conditions low medium high obstacles_u0.25 obstacles_u0.5 obstacles_u1.0] [--timesteps N] [--results
results] [--eval-episodes 1000]``: train every (learned method, condition, seed) of the seed-001 grid (finished runs
are skipped), evaluate the heuristics on the same fixed seeds (cached), then write ``<results>/osl.md``,
``<results>/osl_obstacles.md`` and the training curves ``<results>/osl_curves.png``, ``osl_obstacles_curves.png``.
Runs go to ``<results>/osl/runs/<method>_<condition>_s<seed>/``, heuristics to ``<results>/osl/heuristics/``.

The large hall (issue 24) is six more values of the same axis, ``--conditions large_low large_medium large_high
large_obstacles_u0.25 large_obstacles_u0.5 large_obstacles_u1.0`` (not run by default): every method is evaluated on
the same fixed episodes, and ``<results>/osl_large.md``, ``osl_large_sr_vs_steps_all.png`` and
``osl_large_curves.png`` are written (:mod:`sb3_marl.experiments.osl.large_report`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from sb3_marl.experiments.core.runner import GridRunner
from sb3_marl.experiments.core.study import GridRuns, GridStudy
from sb3_marl.experiments.osl.grid import FLAGS, HEURISTICS, LARGE_CONDITIONS, STANDARD_CONDITIONS, OslRunSpec


class OslStudy(GridStudy[OslRunSpec]):
    """seed 001: odor source localization, the AVW-PPO ablation beside the heuristics"""

    name = "osl"
    flags = FLAGS
    runs_under = "osl"

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        """By default the six conditions of SPEC 2.5; the large hall's are chosen by name."""
        parser.set_defaults(conditions=list(STANDARD_CONDITIONS))

    def execute(self, args: argparse.Namespace, specs: Sequence[OslRunSpec], runner: GridRunner) -> int:
        """Evaluate the heuristics not cached yet, then run the grid."""
        from sb3_marl.experiments.osl.heuristics import run_heuristics

        run_heuristics(args.results, [name for name in args.algos if name in HEURISTICS], args.conditions, args.eval_episodes)
        return super().execute(args, specs, runner)

    def detail(self, result: dict[str, Any]) -> str:
        """:return: the final evaluation's SR, ASS and ASS_all"""
        from sb3_marl.experiments.osl.report import finite, from_final_eval

        final = result.get("final_eval") or {}
        m = {k: finite(final.get(k)) for k in ("SR", "ASS", "ASS_all")} if "SR" in final else from_final_eval(final)
        return f"eval SR {100 * m['SR']:.1f}%, ASS {m['ASS']:.1f}, ASS_all {m['ASS_all']:.1f}"

    def report(self, args: argparse.Namespace, grid: GridRuns[OslRunSpec]) -> str:
        """Write ``osl.md``, ``osl_obstacles.md``, ``osl_large.md`` and their figures, for the conditions asked."""
        from sb3_marl.experiments.osl.large_report import write_large
        from sb3_marl.experiments.osl.report import write_outputs

        written = write_outputs(args.results, grid.folders, grid.results, args.conditions, args.algos, pending=grid.pending)
        large = [c for c in LARGE_CONDITIONS if c in args.conditions]
        if large:
            folders = [(spec, folder) for spec, folder in grid.folders if spec.scenario in large]
            results = [result for result in grid.results if result.get("scenario") in large]
            written += write_large(args.results, folders, results, large, args.algos, pending=grid.pending)
        return f"wrote {', '.join(map(str, written))} ({len(grid.finished)}/{len(grid.specs)} runs)"
