"""
``python -m sb3_marl.experiments warehouse --seeds K --jobs J [--algos maddpg ippo mappo] [--scenarios ...]
[--episodes N] [--results results] [--eval-episodes 200]``: train every (method, scenario, seed) of the seed-000 grid
(finished runs are skipped, interrupted runs with a checkpoint resume), then write ``<results>/warehouse.md`` and
``<results>/warehouse_{reward,distance}.png``. Runs go to ``<results>/warehouse/runs/<method>_<scenario>_s<seed>/``.
"""

from __future__ import annotations

import argparse
from typing import Any

from sb3_marl.experiments.core.study import GridRuns, GridStudy
from sb3_marl.experiments.warehouse.grid import FLAGS, WAREHOUSE_GRID, WarehouseRunSpec, build_warehouse_grid


class WarehouseStudy(GridStudy[WarehouseRunSpec]):
    """seed 000: AGVs in a smart warehouse, the paper's Figs. 7-14 and final metrics"""

    name = "warehouse"
    flags = FLAGS
    runs_under = "warehouse"

    def build(self, args: argparse.Namespace) -> tuple[list[WarehouseRunSpec], list[str]]:
        """:return: the runs asked for (a budget in episodes becomes agent-steps per scenario)"""
        from sb3_marl.registry import ALGOS

        return build_warehouse_grid(
            args.algos, args.scenarios, range(args.seeds), set(ALGOS), args.episodes, args.eval_episodes
        )

    def detail(self, result: dict[str, Any]) -> str:
        """:return: the final evaluation's D_ep and arrival rate"""
        final = result.get("final_eval") or {}
        d_ep, arrival = final.get("D_ep"), final.get("arrival_rate")
        return f"eval D_ep {d_ep:.2f}, arrival {100 * arrival:.1f}%" if d_ep is not None and arrival is not None else "n/a"

    def report(self, args: argparse.Namespace, grid: GridRuns[WarehouseRunSpec]) -> str:
        """Evaluate the reference policies (cached), write ``warehouse.md`` and the curves."""
        from sb3_marl.experiments.warehouse.plot import plot_curves
        from sb3_marl.experiments.warehouse.references import reference_results
        from sb3_marl.experiments.warehouse.report import load_run_blocks, render_markdown

        blocks = load_run_blocks(grid.folders)
        runs = [(spec, result, blocks[spec.name]) for spec, _, result in grid.finished]
        print(f"evaluating the reference policies ({args.eval_episodes} episodes per scenario, cached)", flush=True)
        references = reference_results(args.results, args.scenarios, args.eval_episodes)
        args.results.mkdir(parents=True, exist_ok=True)
        table = args.results / "warehouse.md"
        names = [name for name in WAREHOUSE_GRID if name in args.algos]
        text = render_markdown(
            runs, references, args.scenarios, names, args.eval_episodes, pending=grid.pending, missing=grid.missing
        )
        table.write_text(text)
        plots = plot_curves([(spec, frame) for spec, _, frame in runs], references, args.scenarios, args.results)
        return f"wrote {table} ({len(runs)}/{len(grid.specs)} runs) and {', '.join(str(p) for p in plots)}"
