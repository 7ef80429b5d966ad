"""
``python -m sb3_marl.experiments table2 --seeds K --jobs J [--algos ...] [--scenarios ...] [--timesteps N]
[--results results] [--eval-episodes 1000]``: run the Table 2 grid (finished runs are skipped) and aggregate it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from sb3_marl.experiments.grid import GRID, SCENARIOS, TABLE2_ALGOS, TRAINING_WINDOW, build_grid
from sb3_marl.experiments.runner import GridRunner, read_result
from sb3_marl.experiments.table2 import plot_curves, render_markdown


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``python -m sb3_marl.experiments``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_marl.experiments", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t2 = sub.add_parser("table2", help="the paper's Table 2: rule-based attackers vs learned defenders")
    t2.add_argument("--seeds", type=int, default=6, help="seeds 0..K-1 (the paper has 6)")
    t2.add_argument("--jobs", type=int, default=1, help="runs at once (one subprocess each)")
    t2.add_argument("--algos", nargs="+", default=list(TABLE2_ALGOS), choices=list(GRID), help="the paper's method names")
    t2.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS), help="scenarios")
    t2.add_argument("--timesteps", type=int, default=None, help="agent-steps per run (default: the zoo config's)")
    t2.add_argument("--results", type=Path, default=Path("results"), help="results folder")
    t2.add_argument("--eval-episodes", type=int, default=1000, help="episodes of the deterministic evaluation")
    t2.add_argument("--window", type=int, default=TRAINING_WINDOW, help="training episodes of the paper's evaluation")
    t2.add_argument("--aggregate-only", action="store_true", help="run nothing; only rebuild table2.md and the plots")
    return parser


def table2(args: argparse.Namespace) -> int:
    """
    :param args: parsed ``table2`` arguments
    :return: exit status (1 if a run failed)
    """
    from sb3_marl.registry import ALGOS

    specs, missing = build_grid(
        args.algos,
        args.scenarios,
        range(args.seeds),
        registered=set(ALGOS),
        timesteps=args.timesteps,
        eval_episodes=args.eval_episodes,
        window=args.window,
    )
    for name in missing:
        print(f"warning: {GRID[name].label} needs --algo {GRID[name].algo}, which is not registered: not run", flush=True)
    runner = GridRunner(args.results, jobs=args.jobs)
    failed = 0
    if not args.aggregate_only:
        try:
            outcomes = runner.run(specs)
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        failed = sum(outcome.status == "failed" for outcome in outcomes)
    finished = [(spec, runner.run_dir(spec)) for spec in specs]
    results = []
    runs = []
    for spec, run_dir in finished:
        result = read_result(run_dir)
        if result is not None:
            results.append(result)
            runs.append((spec, run_dir))
    args.results.mkdir(parents=True, exist_ok=True)
    table = args.results / "table2.md"
    table.write_text(render_markdown(results, args.scenarios, args.algos, missing, pending=len(specs) - len(results)))
    plots = plot_curves(runs, args.scenarios, args.results, window=args.window)
    print(f"wrote {table} ({len(results)}/{len(specs)} runs) and {', '.join(str(p) for p in plots)}", flush=True)
    if failed:
        print(f"{failed} run(s) failed; their logs are in {args.results / 'runs'}/<run>/run.log", file=sys.stderr)
    return 1 if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """
    :param argv: arguments (default: ``sys.argv[1:]``)
    :return: exit status
    """
    args = build_parser().parse_args(argv)
    if args.command == "table2":
        return table2(args)
    raise AssertionError(args.command)
