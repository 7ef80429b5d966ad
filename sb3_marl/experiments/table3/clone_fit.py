"""
How good is the clone a Table 3 row starts its attackers from, before any reinforcement learning?

Rows with ``clone_policy`` fit the attackers' fresh actor to a scripted policy before the team run learns
(:mod:`sb3_marl.teams.behaviour_cloning`). For each row, scenario and seed this builds the row's team trainer exactly as
its team run starts (``zoo_configs/teams.yml`` with the row's overrides and env options, the Table 2 defenders of the
same scenario and seed, the run's seed), which fits the clone, and plays:

- the clone, with its softmax (the deterministic action the team runs' attackers play), and
- the scripted policy it was fitted to,

against the Table 2 defenders the row starts from (their argmax, as the team runs and Table 2's reported evaluation
play them), on crossplay's evaluation seeds (``EVAL_SEED`` + k). With a row's final attackers against the same
defenders (``maddpg_tuned_*_br`` rows, whose defenders stay frozen: ``crossplay.md``), this splits the row's MHR into
what the clone brings and what reinforcement learning adds.

``python -m sb3_marl.experiments clone_fit --methods maddpg_tuned_ev_br maddpg_tuned_evc_br --scenarios 5v3 6v4
--seeds 3 [--episodes 1000] [--results results]`` writes ``results/clone_fit.md`` and ``results/clone_fit.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_marl.config import load_team_hyperparams
from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.study import Study
from sb3_marl.experiments.table3.grid import table2_zip
from sb3_marl.experiments.table3.rows import TEAM_ROWS, WARM_STARTS
from sb3_marl.team_evaluation import evaluate_pairing, teams_env_id

#: The defenders' deterministic action (as :mod:`sb3_marl.experiments.table3.evasion`); the clone keeps its own (softmax).
DEFENDER_ACTION = "argmax"


def clone_row(row: str, scenario: str, seed: int, table2_results: Path, out: Path) -> dict[str, Any]:
    """
    Fit a row's clone as its team run starts, and save the cloned attackers.

    :param row: a Table 3 row with ``attacker.clone_policy`` and a Table 2 warm start (:data:`WARM_STARTS`)
    :param scenario: ``<N>v<M>``
    :param seed: the run's seed (also the Table 2 seed of the defenders)
    :param table2_results: the Table 2 results folder
    :param out: folder of the attacker zip
    :return: the scripted policy, the fit's figures (:func:`~sb3_marl.teams.behaviour_cloning.clone_scripted_actor`),
        the attacker zip, the defender zip and the run's env options (the shaping discounts filled in)
    :raises ValueError: for a row that does not clone its attackers or warm-start its defenders
    :raises FileNotFoundError: without the finished Table 2 run (naming the command that makes it)
    """
    from sb3_marl.cli.train_teams import default_teams_config, env_teams, team_specs
    from sb3_marl.common.shaping_discount import with_placeholder_discounts
    from sb3_marl.registry import ALGOS
    from sb3_marl.teams import TeamTrainer
    from sb3_marl.vec_env import make_vec_env

    spec = TEAM_ROWS[row]
    if "attacker.clone_policy" not in spec.hyperparams or row not in WARM_STARTS:
        raise ValueError(f"{row}: clone_fit needs a Table 3 row that clones its attackers and warm-starts its defenders")
    defender = table2_zip(table2_results, WARM_STARTS[row], scenario, seed)
    env_id = teams_env_id(scenario)
    overrides: dict[str, Any] = {
        **spec.hyperparams,
        "defender.init_actor_from": str(defender),
        "env_kwargs": dict(spec.env_kwargs),
    }
    teams = env_teams(env_id, with_placeholder_discounts(env_id, spec.env_kwargs))  # the discounts are filled next
    config = load_team_hyperparams(default_teams_config(), env_id, ALGOS, team_names=teams, overrides=overrides)
    env = make_vec_env(env_id, n_envs=config.n_envs, seed=seed, env_kwargs=config.env_kwargs)
    trainer = TeamTrainer(env, team_specs(config), seed=seed)
    try:
        attacker = trainer.save(out, f"{row}_{scenario}_s{seed}")["attacker"]
    finally:
        trainer.close()
    fit = trainer.clones["attacker"]
    return {
        "policy": fit["policy"],
        "fit": fit,
        "attacker": str(attacker),
        "defender": str(defender),
        "env_kwargs": dict(config.env_kwargs),
    }


def evaluate_clone(row: str, scenario: str, seed: int, table2_results: Path, episodes: int, out: Path) -> dict[str, Any]:
    """:return: :func:`clone_row`'s figures with the MHR / MSR of the clone and of its scripted policy against the
    row's Table 2 defenders (``episodes`` episodes each)"""
    cloned = clone_row(row, scenario, seed, table2_results, out)
    played = {}
    for name, attacker in (("clone", cloned["attacker"]), ("script", cloned["policy"])):
        summary = evaluate_pairing(
            teams_env_id(scenario),
            attacker,
            cloned["defender"],
            n_episodes=episodes,
            seed=EVAL_SEED,
            env_kwargs=cloned["env_kwargs"],
            deterministic_action={"defender": DEFENDER_ACTION},
        )
        played[name] = {"MHR": summary["MHR"], "MSR": summary["MSR"], "actions": summary["deterministic_action"]}
    print(f"clone_fit {row} {scenario} s{seed}: L1 {cloned['fit']['l1_after']:.3f}, {played}", flush=True)
    return {"row": row, "scenario": scenario, "seed": seed, "fit": cloned["fit"], **played}


def render_markdown(records: Sequence[Mapping[str, Any]], episodes: int) -> str:
    """:return: ``clone_fit.md``: per row, scenario and seed the fit and the MHR (MSR) of clone and script, then
    the means over seeds"""
    lines = [
        "# How close are the cloned attackers before reinforcement learning?",
        "",
        "Each Table 3 row below starts its attackers as a clone of a scripted policy. The clone here is fitted exactly "
        "as the row's team run starts (same config, env, seed and Table 2 defenders), then plays those defenders "
        f"({DEFENDER_ACTION}) with its softmax, beside the scripted policy itself, on crossplay's evaluation seeds "
        f"{EVAL_SEED} + k, {episodes} episodes each. L1 is the held-out mean L1 distance between the clone's softmax and "
        "the scripted action (0: a perfect copy, 2: the largest).",
        "",
        "| row | scenario | seed | samples | Adam steps | L1 | clone MHR (MSR) | script MHR (MSR) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        fit = r["fit"]
        cells = [f"{100 * r[k]['MHR']:.2f}% ({100 * r[k]['MSR']:.1f}%)" for k in ("clone", "script")]
        lines.append(
            f"| {r['row']} | {r['scenario']} | {r['seed']} | {fit['samples']} | {fit['gradient_steps']} | "
            f"{fit['l1_after']:.3f} | " + " | ".join(cells) + " |"
        )
    lines += ["", "| row | scenario | seeds | L1 | clone MHR | script MHR | clone - script |", "|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["row"], r["scenario"]), []).append(r)
    for (row, scenario), group in groups.items():
        l1 = np.array([r["fit"]["l1_after"] for r in group])
        clone = np.array([100 * r["clone"]["MHR"] for r in group])
        script = np.array([100 * r["script"]["MHR"] for r in group])
        gap = clone - script
        lines.append(
            f"| {row} | {scenario} | {len(group)} | {l1.mean():.3f} | {clone.mean():.2f}% | {script.mean():.2f}% | "
            f"{gap.mean():+.2f} ± {gap.std(ddof=1) if len(gap) > 1 else 0.0:.2f} pp |"
        )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """:return: exit status; writes ``clone_fit.md`` and ``clone_fit.json`` into ``--results``"""
    th.set_num_threads(args.num_threads)
    table2_results = args.table2_results or args.results
    with tempfile.TemporaryDirectory() as out:
        records = [
            evaluate_clone(row, scenario, seed, table2_results, args.episodes, Path(out))
            for row in args.methods
            for scenario in args.scenarios
            for seed in range(args.seeds)
        ]
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "clone_fit.json").write_text(json.dumps(records, indent=1))
    (args.results / "clone_fit.md").write_text(render_markdown(records, args.episodes))
    print(f"wrote {args.results / 'clone_fit.md'}")
    return 0


class CloneFitStudy(Study):
    """the cloned attackers of Table 3 rows before learning, against Table 2's defenders"""

    name = "clone_fit"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The flags of ``clone_fit``."""
        cloned = [
            name for name, row in TEAM_ROWS.items() if "attacker.clone_policy" in row.hyperparams and name in WARM_STARTS
        ]
        parser.add_argument("--methods", nargs="+", default=["maddpg_tuned_ev_br"], choices=cloned, help="Table 3 rows")
        parser.add_argument("--scenarios", nargs="+", default=["5v3", "6v4"], help="scenarios (<N>v<M>)")
        parser.add_argument("--seeds", type=int, default=3, help="seeds 0..K-1 (runs and Table 2 defenders)")
        parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per pairing")
        parser.add_argument("--results", type=Path, default=Path("results"), help="results folder (writes clone_fit.md there)")
        parser.add_argument("--table2-results", type=Path, default=None, help="results folder of Table 2 (default: --results)")
        parser.add_argument("--num-threads", type=int, default=1, help="torch threads (1, as the experiment runs)")

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status"""
        return run(args)
