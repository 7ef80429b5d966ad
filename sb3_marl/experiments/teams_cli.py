"""
``python -m sb3_marl.experiments table3 --seeds K --jobs J [--methods ...] [--scenarios ...] [--timesteps N]`` and
``python -m sb3_marl.experiments crossplay [--seeds K] [--methods ...] [--scenarios ...] [--deterministic-action A]``:
seed 002's Table 3 (learned attackers against learned defenders, beside Table 2's rule-attacker rows) and the
cross-play of its teams.

``table3`` runs every (method, scenario, seed) team run not finished yet (one ``run_teams`` subprocess each, ``--jobs``
at a time; a finished run has ``result.json`` and is skipped, and a killed one resumes from its latest team checkpoint,
written every ``--save-freq`` agent-steps), then writes
``<results>/table3.md`` and ``table3_{MAR,MHR,MSR}.png``. ``--timesteps`` counts *defender* agent-steps, the unit of
the Table 2 runs (default 1M, as there); the shared env then runs ``N / M x (N + M)`` agent-steps.
``crossplay`` plays the finished runs' teams against other opponents and writes ``<results>/crossplay.md``.
``--methods maddpg_tuned_warm`` is ``maddpg_tuned`` with the defenders' actor warm-started from the Table 2
``maddpg_tuned`` run of the same scenario and seed under ``--table2-results`` (exit 2 naming the Table 2 command if it
has not finished).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_marl.experiments.grid import SCENARIOS, TRAINING_WINDOW
from sb3_marl.experiments.runner import read_result
from sb3_marl.experiments.table3 import (
    TABLE3_METHODS,
    TEAM_ROWS,
    TeamGridRunner,
    build_team_grid,
    plot_curves,
    render_markdown,
    rule_results,
    write_summary_json,
)
from sb3_marl.maddpg.policies import DETERMINISTIC_ACTIONS

#: Agent-steps of the shared env between the team checkpoints of a run (about 10 per run of the default length).
DEFAULT_SAVE_FREQ = 200_000


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=6, help="seeds 0..K-1 (the paper has 6)")
    p.add_argument("--methods", nargs="+", default=list(TABLE3_METHODS), choices=list(TEAM_ROWS), help="methods")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS), help="scenarios")
    p.add_argument("--timesteps", type=int, default=None, help="defender agent-steps per run (default 1M, as Table 2)")
    p.add_argument("--results", type=Path, default=Path("results"), help="results folder (team runs in <results>/runs)")
    p.add_argument("--eval-episodes", type=int, default=1000, help="episodes of each deterministic evaluation")
    p.add_argument("--window", type=int, default=TRAINING_WINDOW, help="training episodes of the paper's evaluation")


def add_parsers(sub: Any) -> None:
    """Add ``table3`` and ``crossplay`` to the subcommands of ``python -m sb3_marl.experiments``."""
    t3 = sub.add_parser("table3", help="the paper's Table 3: learned attackers vs learned defenders")
    _common(t3)
    t3.add_argument("--jobs", type=int, default=1, help="runs at once (one subprocess each)")
    t3.add_argument("--table2-results", type=Path, default=None, help="results folder of Table 2 (default: --results)")
    t3.add_argument("--aggregate-only", action="store_true", help="run nothing; only rebuild table3.md and the plots")
    t3.add_argument(
        "--save-freq",
        type=int,
        default=DEFAULT_SAVE_FREQ,
        help="team checkpoint every n agent-steps of the shared env, so that a killed run resumes (negative: never)",
    )
    cp = sub.add_parser("crossplay", help="Table 3's learned teams against rule attackers, other seeds, greedy defenders")
    _common(cp)
    cp.add_argument(
        "--deterministic-action",
        default=None,
        choices=list(DETERMINISTIC_ACTIONS),
        help="deterministic action of every MADDPG zip (default: each zip's own policy_kwargs); kept apart from the others",
    )


def table3(args: argparse.Namespace) -> int:
    """:return: exit status (1 if a run failed)"""
    table2_results = args.table2_results or args.results
    specs = build_team_grid(
        args.methods, args.scenarios, range(args.seeds), args.timesteps, args.eval_episodes, args.window, table2_results
    )
    extra = ["--save-freq", str(args.save_freq)] if args.save_freq > 0 else []
    runner = TeamGridRunner(args.results, jobs=args.jobs, extra_args=extra)
    failed = 0
    if not args.aggregate_only:
        for spec in specs:  # warm-started rows need their Table 2 runs: say which before any run starts
            if read_result(runner.run_dir(spec)) is None:
                try:
                    spec.init_actor_from()
                except FileNotFoundError as err:
                    print(f"table3: {spec.name}: {err}", file=sys.stderr)
                    return 2
        try:
            outcomes = runner.run(specs)
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        failed = sum(outcome.status == "failed" for outcome in outcomes)
    runs, learned = [], []
    for spec in specs:
        result = read_result(runner.run_dir(spec))
        if result is not None:
            runs.append((spec, runner.run_dir(spec)))
            learned.append(result)
    rule = rule_results(table2_results, args.methods, args.scenarios, range(args.seeds))
    args.results.mkdir(parents=True, exist_ok=True)
    table = args.results / "table3.md"
    table.write_text(render_markdown(learned, rule, args.scenarios, args.methods, pending=len(specs) - len(learned)))
    write_summary_json(args.results / "table3_runs.json", learned)
    plots = plot_curves(runs, args.scenarios, args.results, window=args.window)
    print(f"wrote {table} ({len(learned)}/{len(specs)} team runs, {len(rule)} rule runs) and {', '.join(map(str, plots))}")
    if failed:
        print(f"{failed} run(s) failed; their logs are in {args.results / 'runs'}/<run>/run.log", file=sys.stderr)
    return 1 if failed else 0


def crossplay_command(args: argparse.Namespace) -> int:
    """:return: exit status (1 without finished team runs)"""
    from sb3_marl.experiments.crossplay import ACTION_VARIANTS, crossplay
    from sb3_marl.experiments.crossplay import render_markdown as render_crossplay

    specs = build_team_grid(args.methods, args.scenarios, range(args.seeds), args.timesteps, args.eval_episodes, args.window)
    runner = TeamGridRunner(args.results)
    runs = []
    for spec in specs:
        result = read_result(runner.run_dir(spec))
        if result is not None:
            runs.append((spec, runner.run_dir(spec), result))
    if not runs:
        print(f"no finished team runs in {args.results / 'runs'}: run `table3` first", file=sys.stderr)
        return 1
    action = args.deterministic_action
    variants = {
        variant: crossplay(
            runs, args.results, episodes=args.eval_episodes, deterministic_action=variant, play=variant == action
        )
        for variant in ACTION_VARIANTS
    }  # the asked-for variant is played; the others' pairings played before are shown beside it
    path = args.results / "crossplay.md"
    path.write_text(render_crossplay({}, args.eval_episodes, variants={k: v for k, v in variants.items() if v}))
    print(f"wrote {path} ({len(runs)} team runs, deterministic action: {action or 'each zip own'})")
    return 0


def run(args: argparse.Namespace) -> int:
    """:return: the exit status of ``table3`` or ``crossplay``"""
    return table3(args) if args.command == "table3" else crossplay_command(args)
