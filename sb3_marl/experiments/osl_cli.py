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
import sys
from pathlib import Path
from typing import Any

from sb3_marl.experiments.osl_grid import DEFAULT_OSL_ALGOS, HEURISTICS, OSL_CONDITIONS, OSL_GRID, build_osl_grid
from sb3_marl.experiments.runner import GridRunner, RunOutcome, read_result


def add_parser(sub: Any) -> None:
    """:param sub: the subparsers of ``python -m sb3_marl.experiments``"""
    p = sub.add_parser("osl", help="seed 001: odor source localization, the AVW-PPO ablation beside the heuristics")
    p.add_argument("--seeds", type=int, default=3, help="training seeds 0..K-1 of the learned methods")
    p.add_argument("--jobs", type=int, default=1, help="runs at once (one subprocess each)")
    p.add_argument("--algos", nargs="+", default=list(DEFAULT_OSL_ALGOS), choices=[*OSL_GRID, *HEURISTICS], help="methods")
    p.add_argument("--conditions", nargs="+", default=list(OSL_CONDITIONS), choices=list(OSL_CONDITIONS), help="conditions")
    p.add_argument("--timesteps", type=int, default=None, help="agent-steps per run (default: the zoo config's)")
    p.add_argument("--results", type=Path, default=Path("results"), help="results folder")
    p.add_argument("--eval-episodes", type=int, default=1000, help="episodes of every deterministic evaluation")
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every n agent-steps (a killed run resumes)")
    p.add_argument("--aggregate-only", action="store_true", help="run nothing; only rebuild the tables and plots")


def describe(outcome: RunOutcome, run_dir: Path) -> str:
    """:return: a one-line account of a finished odor run"""
    from sb3_marl.experiments.osl import from_final_eval

    if outcome.status != "done" or outcome.result is None:
        return f"FAILED {outcome.spec.name} (exit {outcome.returncode}; see {run_dir / 'run.log'})"
    m = from_final_eval(outcome.result.get("final_eval") or {})
    return (
        f"done {outcome.spec.name} in {outcome.seconds:.0f} s ({outcome.result.get('agent_steps_per_s', 0):.0f} "
        f"agent-steps/s; eval SR {100 * m['SR']:.1f}%, ASS {m['ASS']:.1f}, ASS_all {m['ASS_all']:.1f})"
    )


def run(args: argparse.Namespace) -> int:
    """
    :param args: parsed ``osl`` arguments
    :return: exit status (1 if a run failed, 130 if interrupted)
    """
    from sb3_marl.experiments.osl import run_heuristics, write_outputs
    from sb3_marl.registry import ALGOS

    specs, missing = build_osl_grid(
        args.algos, args.conditions, range(args.seeds), set(ALGOS), args.timesteps, args.eval_episodes
    )
    for name in missing:
        print(f"warning: {name} needs --algo {OSL_GRID[name].algo}, which is not registered: not run", flush=True)
    extra = ["--save-freq", str(args.save_freq)] if args.save_freq > 0 else []
    runner = GridRunner(args.results / "osl", jobs=args.jobs, describe_run=describe, extra_args=extra)
    failed = 0
    heuristics = [name for name in args.algos if name in HEURISTICS]
    if not args.aggregate_only:
        try:
            run_heuristics(args.results, heuristics, args.conditions, args.eval_episodes)
            outcomes = runner.run(specs)
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        failed = sum(outcome.status == "failed" for outcome in outcomes)
    finished = [(spec, runner.run_dir(spec)) for spec in specs if read_result(runner.run_dir(spec)) is not None]
    results = [read_result(run_dir) or {} for _, run_dir in finished]
    written = write_outputs(args.results, finished, results, args.conditions, args.algos, pending=len(specs) - len(finished))
    print(f"wrote {', '.join(map(str, written))} ({len(finished)}/{len(specs)} runs)", flush=True)
    if failed:
        print(f"{failed} run(s) failed; their logs are in {runner.results / 'runs'}/<run>/run.log", file=sys.stderr)
    return 1 if failed else 0
