"""
``python -m sb3_marl.experiments osl --seeds K --jobs J [--algos ppo ppo_av ppo_w avwppo dqn surge_cast chemotaxis
random] [--conditions low medium high obstacles_u0.25 obstacles_u0.5 obstacles_u1.0] [--timesteps N] [--results
results] [--eval-episodes 1000]``: train every (learned method, condition, seed) of the seed-001 grid (finished runs
are skipped), evaluate the heuristics on the same fixed seeds (cached), then write ``<results>/osl.md``,
``<results>/osl_obstacles.md`` and the training curves ``<results>/osl_curves.png``, ``osl_obstacles_curves.png``.
Runs go to ``<results>/osl/runs/<method>_<condition>_s<seed>/``, heuristics to ``<results>/osl/heuristics/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from sb3_marl.experiments.core.runner import GridRunner
from sb3_marl.experiments.core.study import GridRuns, GridStudy
from sb3_marl.experiments.osl.grid import FLAGS, HEURISTICS, OslRunSpec


class OslStudy(GridStudy[OslRunSpec]):
    """seed 001: odor source localization, the AVW-PPO ablation beside the heuristics"""

    name = "osl"
    flags = FLAGS
    runs_under = "osl"

    def execute(self, args: argparse.Namespace, specs: Sequence[OslRunSpec], runner: GridRunner) -> int:
        """Evaluate the heuristics not cached yet, then run the grid."""
        from sb3_marl.experiments.osl.heuristics import run_heuristics

        run_heuristics(args.results, [name for name in args.algos if name in HEURISTICS], args.conditions, args.eval_episodes)
        return super().execute(args, specs, runner)

    def detail(self, result: dict[str, Any]) -> str:
        """:return: the final evaluation's SR, ASS and ASS_all"""
        from sb3_marl.experiments.osl.report import from_final_eval

        m = from_final_eval(result.get("final_eval") or {})
        return f"eval SR {100 * m['SR']:.1f}%, ASS {m['ASS']:.1f}, ASS_all {m['ASS_all']:.1f}"

    def report(self, args: argparse.Namespace, grid: GridRuns[OslRunSpec]) -> str:
        """Write ``osl.md``, ``osl_obstacles.md`` and their curves."""
        from sb3_marl.experiments.osl.report import write_outputs

        written = write_outputs(args.results, grid.folders, grid.results, args.conditions, args.algos, pending=grid.pending)
        return f"wrote {', '.join(map(str, written))} ({len(grid.finished)}/{len(grid.specs)} runs)"
