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
from collections.abc import Sequence
from pathlib import Path

from sb3_marl.experiments.core.flags import add_aggregate_only, add_jobs, add_save_freq
from sb3_marl.experiments.core.runner import GridRunner, read_result
from sb3_marl.experiments.core.study import GridRuns, GridStudy, Study
from sb3_marl.experiments.table3.grid import FLAGS, TeamRunSpec, build_team_grid, rule_results
from sb3_marl.experiments.table3.plot import plot_curves
from sb3_marl.experiments.table3.report import render_markdown, write_summary_json
from sb3_marl.maddpg.policies import DETERMINISTIC_ACTIONS

#: Agent-steps of the shared env between the team checkpoints of a run (about 10 per run of the default length).
DEFAULT_SAVE_FREQ = 200_000


def team_grid(args: argparse.Namespace, table2_results: Path | None = None) -> list[TeamRunSpec]:
    """:return: the team runs the flags ask for"""
    return build_team_grid(
        args.methods, args.scenarios, range(args.seeds), args.timesteps, args.eval_episodes, args.window, table2_results
    )


class Table3Study(GridStudy[TeamRunSpec]):
    """the paper's Table 3: learned attackers vs learned defenders"""

    name = "table3"
    flags = FLAGS

    def build(self, args: argparse.Namespace) -> tuple[list[TeamRunSpec], list[str]]:
        """:return: the team runs asked for (every row can run)"""
        return team_grid(args, args.table2_results or args.results), []

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        """The Table 2 runs it reads, the team checkpoints."""
        add_jobs(parser)
        parser.add_argument("--table2-results", type=Path, default=None, help="results folder of Table 2 (default: --results)")
        add_aggregate_only(parser, "table3.md and the plots")
        add_save_freq(
            parser,
            "team checkpoint every n agent-steps of the shared env, so that a killed run resumes (negative: never)",
            DEFAULT_SAVE_FREQ,
        )

    def prepare(self, args: argparse.Namespace, specs: Sequence[TeamRunSpec], runner: GridRunner) -> int | None:
        """Warm-started rows need their Table 2 runs: say which before any run starts (exit 2)."""
        for spec in specs:
            if read_result(runner.run_dir(spec)) is None:
                try:
                    spec.init_actor_from()
                except FileNotFoundError as err:
                    print(f"table3: {spec.name}: {err}", file=sys.stderr)
                    return 2
        return None

    def report(self, args: argparse.Namespace, grid: GridRuns[TeamRunSpec]) -> str:
        """Write ``table3.md``, ``table3_runs.json`` and ``table3_{MAR,MHR,MSR}.png``."""
        rule = rule_results(args.table2_results or args.results, args.methods, args.scenarios, range(args.seeds))
        args.results.mkdir(parents=True, exist_ok=True)
        table = args.results / "table3.md"
        table.write_text(render_markdown(grid.results, rule, args.scenarios, args.methods, pending=grid.pending))
        write_summary_json(args.results / "table3_runs.json", grid.results)
        plots = ", ".join(map(str, plot_curves(grid.folders, args.scenarios, args.results, args.window)))
        return f"wrote {table} ({len(grid.finished)}/{len(grid.specs)} team runs, {len(rule)} rule runs) and {plots}"


class CrossplayStudy(Study):
    """Table 3's learned teams against rule attackers, other seeds, greedy defenders"""

    name = "crossplay"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Table 3's grid flags and the deterministic action."""
        FLAGS.add_to(parser)
        parser.add_argument(
            "--deterministic-action",
            default=None,
            choices=list(DETERMINISTIC_ACTIONS),
            help="deterministic action of every MADDPG zip (default: each zip's own policy_kwargs); "
            "kept apart from the others",
        )

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status (1 without finished team runs)"""
        from sb3_marl.experiments.table3.crossplay import ACTION_VARIANTS, crossplay
        from sb3_marl.experiments.table3.crossplay import render_markdown as render_crossplay

        runner = GridRunner(args.results)
        runs = []
        for spec in team_grid(args):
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
