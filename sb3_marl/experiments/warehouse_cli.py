"""
``python -m sb3_marl.experiments warehouse --seeds K --jobs J [--algos maddpg ippo mappo] [--scenarios ...]
[--episodes N] [--results results] [--eval-episodes 200]``: train every (method, scenario, seed) of the seed-000 grid
(finished runs are skipped, interrupted runs with a checkpoint resume), then write ``<results>/warehouse.md`` and
``<results>/warehouse_{reward,distance}.png``. Runs go to ``<results>/warehouse/runs/<method>_<scenario>_s<seed>/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_marl.experiments.runner import GridRunner, RunOutcome, read_result
from sb3_marl.experiments.warehouse_grid import (
    DEFAULT_ALGOS,
    WAREHOUSE_GRID,
    WAREHOUSE_SCENARIOS,
    build_warehouse_grid,
)


def add_parser(sub: Any) -> None:
    """:param sub: the subparsers of ``python -m sb3_marl.experiments``"""
    p = sub.add_parser("warehouse", help="seed 000: AGVs in a smart warehouse, the paper's Figs. 7-14 and final metrics")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..K-1 (3 per scenario, SPEC 1.5)")
    p.add_argument("--jobs", type=int, default=1, help="runs at once (one subprocess each)")
    p.add_argument("--algos", nargs="+", default=list(DEFAULT_ALGOS), choices=list(WAREHOUSE_GRID), help="methods")
    p.add_argument(
        "--scenarios", nargs="+", default=list(WAREHOUSE_SCENARIOS), choices=list(WAREHOUSE_SCENARIOS), help="scenarios"
    )
    p.add_argument("--episodes", type=int, default=None, help="training episodes per run (default: the zoo config's)")
    p.add_argument("--results", type=Path, default=Path("results"), help="results folder")
    p.add_argument("--eval-episodes", type=int, default=200, help="episodes of the deterministic evaluations")
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every n agent-steps (a killed run resumes)")
    p.add_argument("--aggregate-only", action="store_true", help="run nothing; only rebuild warehouse.md and the plots")


def describe(outcome: RunOutcome, run_dir: Path) -> str:
    """:return: a one-line account of a finished warehouse run"""
    if outcome.status != "done" or outcome.result is None:
        return f"FAILED {outcome.spec.name} (exit {outcome.returncode}; see {run_dir / 'run.log'})"
    final = outcome.result.get("final_eval") or {}
    d_ep, arrival = final.get("D_ep"), final.get("arrival_rate")
    text = f"eval D_ep {d_ep:.2f}, arrival {100 * arrival:.1f}%" if d_ep is not None and arrival is not None else "n/a"
    return (
        f"done {outcome.spec.name} in {outcome.seconds:.0f} s "
        f"({outcome.result.get('agent_steps_per_s', 0):.0f} agent-steps/s; {text})"
    )


def run(args: argparse.Namespace) -> int:
    """
    :param args: parsed ``warehouse`` arguments
    :return: exit status (1 if a run failed, 130 if interrupted)
    """
    from sb3_marl.experiments.warehouse import load_frames, plot_curves, reference_results, render_markdown
    from sb3_marl.registry import ALGOS

    specs, missing = build_warehouse_grid(
        args.algos, args.scenarios, range(args.seeds), set(ALGOS), args.episodes, args.eval_episodes
    )
    for name in missing:
        print(f"warning: {name} needs --algo {WAREHOUSE_GRID[name].algo}, which is not registered: not run", flush=True)
    runner = GridRunner(args.results / "warehouse", jobs=args.jobs, describe_run=describe, extra_args=_save_args(args))
    failed = 0
    if not args.aggregate_only:
        try:
            outcomes = runner.run(specs)
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        failed = sum(outcome.status == "failed" for outcome in outcomes)
    finished = [(spec, runner.run_dir(spec)) for spec in specs if read_result(runner.run_dir(spec)) is not None]
    frames = load_frames(finished)
    runs = [(spec, read_result(run_dir) or {}, frames[spec.name]) for spec, run_dir in finished]
    print(f"evaluating the reference policies ({args.eval_episodes} episodes per scenario, cached)", flush=True)
    references = reference_results(args.results, args.scenarios, args.eval_episodes)
    args.results.mkdir(parents=True, exist_ok=True)
    table = args.results / "warehouse.md"
    names = [name for name in WAREHOUSE_GRID if name in args.algos]
    text = render_markdown(
        runs, references, args.scenarios, names, args.eval_episodes, pending=len(specs) - len(runs), missing=missing
    )
    table.write_text(text)
    plots = plot_curves([(spec, frame) for spec, _, frame in runs], references, args.scenarios, args.results)
    print(f"wrote {table} ({len(runs)}/{len(specs)} runs) and {', '.join(str(p) for p in plots)}", flush=True)
    if failed:
        print(f"{failed} run(s) failed; their logs are in {args.results / 'warehouse' / 'runs'}/<run>/run.log")
    return 1 if failed else 0


def _save_args(args: argparse.Namespace) -> list[str]:
    """:return: extra ``run_one`` flags: ``--save-freq`` when checkpoints are asked for"""
    return ["--save-freq", str(args.save_freq)] if args.save_freq > 0 else []
