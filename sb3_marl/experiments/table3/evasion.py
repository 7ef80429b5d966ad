"""
Is the rule a best response to trained defenders? Scripted evasive attackers against Table 2's defenders.

Table 3's first quality bar asks learned attackers to hit more than the rule against the same defenders. This
measures the room there is: the rule heads straight at the zone, the evasive attackers
(:func:`envs.defense_attack.policies.evasive_directions`) head there too but are pushed away from the defenders near
them.

1. **Tuning**: every point of :data:`EVASION_GRID` plays the final defenders of Table 2's ``maddpg_tuned`` seed-0 run
   on the tuning seeds (:data:`TUNING_SEED`, apart from the evaluation seeds); the point with the highest MHR wins.
2. **Evaluation**: on crossplay's evaluation seeds (``EVAL_SEED``), the rule heading with the same agents'
   dynamics (``rule_dynamics``), the rule of the kinematic game (``rule``, crossplay's column) and the tuned evasive
   attackers play the final defenders of every Table 2 seed; evasive minus ``rule_dynamics`` is paired over seeds
   (``scipy.stats.ttest_rel``).

``python -m sb3_marl.experiments evasion --scenarios 5v3 6v4 --seeds 3 [--episodes 1000] [--results results]``
writes ``results/evasion.md`` and ``results/evasion.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from envs.defense_attack.policies import evasive_policy
from sb3_marl.evaluation import ReferencePolicy, evaluate_episodes
from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.study import Study
from sb3_marl.experiments.table3.grid import table2_zip
from sb3_marl.team_evaluation import RULE_DYNAMICS, build_pairing, evaluate_pairing, teams_env_id

#: The parameters of :func:`~envs.defense_attack.policies.evasive_directions` tried in the tuning step.
EVASION_GRID: dict[str, tuple[float, ...]] = {
    "radius": (0.2, 0.35, 0.5),
    "weight": (0.5, 1.5, 4.0),
    "tangent": (0.0, 1.0),
}
#: Base seed of the tuning episodes (the evaluation uses ``EVAL_SEED``, so the chosen point is judged on new games).
TUNING_SEED = 20_000
#: The Table 2 method whose defenders the attackers play (the defenders of Table 3's tuned rows start from it).
DEFENDERS = "maddpg_tuned"
#: The defenders' deterministic action: the argmax, as Table 3's team runs play the copied Table 2 actor (teams.yml)
#: and as Table 2's reported evaluation (the Table 2 zips themselves keep the softmax they were trained with).
DEFENDER_ACTION = "argmax"


def play_evasive(defender: str | Path, scenario: str, params: Mapping[str, float], episodes: int, seed: int) -> dict[str, Any]:
    """
    :param defender: a defender zip
    :param scenario: ``<N>v<M>``
    :param params: ``radius``, ``weight``, ``tangent`` of the evasive attackers
    :param episodes: episodes
    :param seed: base seed of the env copies
    :return: the summary of :meth:`~sb3_marl.evaluation.EvaluationResult.summary` (MHR, MSR, MAR, ...)
    """
    pairing = build_pairing(
        teams_env_id(scenario), "evasive", defender, n_envs=min(episodes, 50), seed=seed, deterministic_action=DEFENDER_ACTION
    )
    try:
        layout = pairing.env.layout
        config = pairing.env.get_attr("config")[0]
        pairing.policy.sides["attacker"] = ReferencePolicy(
            partial(evasive_policy, radius=params["radius"], weight=params["weight"], tangent=params["tangent"]),
            config,
            list(layout.teams) * layout.n_copies,
        )
        return evaluate_episodes(pairing.policy, pairing.env, n_eval_episodes=episodes, seed=seed).summary()
    finally:
        pairing.env.close()


def tune(defender: str | Path, scenario: str, episodes: int) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """
    :param defender: the defender zip the grid plays
    :param scenario: ``<N>v<M>``
    :param episodes: episodes per grid point
    :return: the grid point with the highest MHR against ``defender`` on the tuning seeds, and every point's MHR/MSR
    """
    trials = []
    for values in itertools.product(*EVASION_GRID.values()):
        params = dict(zip(EVASION_GRID, values, strict=True))
        summary = play_evasive(defender, scenario, params, episodes, TUNING_SEED)
        trials.append({**params, "MHR": summary["MHR"], "MSR": summary["MSR"]})
        print(f"evasion {scenario} tuning {params}: MHR {summary['MHR']:.4f}", flush=True)
    best = max(trials, key=lambda trial: trial["MHR"])
    return {key: best[key] for key in EVASION_GRID}, trials


def evaluate_scenario(results: Path, scenario: str, seeds: int, episodes: int, tuning_episodes: int) -> dict[str, Any]:
    """
    :param results: the results folder holding Table 2's runs
    :param scenario: ``<N>v<M>``
    :param seeds: Table 2 seeds ``0..seeds-1`` whose defenders are played
    :param episodes: evaluation episodes per pairing
    :param tuning_episodes: episodes per grid point
    :return: the tuned parameters, the tuning trials and, per seed, MHR/MSR of each attacker
    """
    params, trials = tune(table2_zip(results, DEFENDERS, scenario, 0), scenario, tuning_episodes)
    per_seed = []
    for seed in range(seeds):
        defender = table2_zip(results, DEFENDERS, scenario, seed)
        row: dict[str, Any] = {"seed": seed}
        for name in ("rule", RULE_DYNAMICS):
            summary = evaluate_pairing(
                teams_env_id(scenario),
                name,
                defender,
                n_episodes=episodes,
                seed=EVAL_SEED,
                deterministic_action=DEFENDER_ACTION,
            )
            row[name] = {"MHR": summary["MHR"], "MSR": summary["MSR"]}
        summary = play_evasive(defender, scenario, params, episodes, EVAL_SEED)
        row["evasive"] = {"MHR": summary["MHR"], "MSR": summary["MSR"]}
        print(f"evasion {scenario} seed {seed}: {row}", flush=True)
        per_seed.append(row)
    return {"scenario": scenario, "params": params, "tuning": trials, "seeds": per_seed, "episodes": episodes}


def _paired(per_seed: Sequence[Mapping[str, Any]]) -> str:
    gain = np.array([100 * (row["evasive"]["MHR"] - row[RULE_DYNAMICS]["MHR"]) for row in per_seed])
    cell = f"{gain.mean():+.2f} ± {gain.std():.2f} pp"
    if len(gain) < 2 or gain.std() == 0:
        return f"{cell} | n/a"
    evasive = [row["evasive"]["MHR"] for row in per_seed]
    rule = [row[RULE_DYNAMICS]["MHR"] for row in per_seed]
    return f"{cell} | {float(stats.ttest_rel(evasive, rule).pvalue):.3g}"


def render_markdown(scenarios: Sequence[Mapping[str, Any]]) -> str:
    """:return: ``evasion.md``: per scenario the tuned point, per seed the MHR (MSR) of each attacker, the paired gain"""
    lines = [
        "# Scripted evasive attackers against Table 2's trained defenders",
        "",
        "Is the rule (straight at the zone) already the best reply to the trained defenders? The evasive attackers "
        "head for the zone too, pushed away from defenders within `radius` (`envs/defense_attack/policies.py`). Their "
        f"parameters are the best point of the {int(np.prod([len(v) for v in EVASION_GRID.values()]))}-point grid against the "
        f"seed-0 defenders of Table 2's `{DEFENDERS}` on tuning seeds {TUNING_SEED} + k; every pairing below plays "
        f"crossplay's evaluation seeds {EVAL_SEED} + k (deterministic defenders playing the {DEFENDER_ACTION} of their "
        "logits, as in Table 2's reported evaluation and in the team runs that copy them). "
        "`rule_dynamics` is the rule heading played by attacker agents (the evasive attackers' dynamics); `rule` is "
        "the kinematic game's rule (crossplay's column). The gain is evasive minus `rule_dynamics`, paired over seeds "
        "(`scipy.stats.ttest_rel`, two-tailed p).",
        "",
        "Command: `python -m sb3_marl.experiments evasion --scenarios "
        + " ".join(s["scenario"] for s in scenarios)
        + f" --seeds {max(len(s['seeds']) for s in scenarios)} --episodes {scenarios[0]['episodes']}`",
        "",
        "| scenario | seed | rule MHR (MSR) | rule_dynamics MHR (MSR) | evasive MHR (MSR) |",
        "|---|---|---|---|---|",
    ]
    for scenario in scenarios:
        for row in scenario["seeds"]:
            cells = [f"{100 * row[k]['MHR']:.2f}% ({100 * row[k]['MSR']:.1f}%)" for k in ("rule", RULE_DYNAMICS, "evasive")]
            lines.append(f"| {scenario['scenario']} | {row['seed']} | " + " | ".join(cells) + " |")
    lines += ["", "| scenario | tuned radius, weight, tangent | evasive - rule_dynamics, MHR | p |", "|---|---|---|---|"]
    for scenario in scenarios:
        p = scenario["params"]
        lines.append(
            f"| {scenario['scenario']} | {p['radius']:g}, {p['weight']:g}, {p['tangent']:g} | {_paired(scenario['seeds'])} |"
        )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """:return: exit status; writes ``evasion.md`` and ``evasion.json`` into ``--results``"""
    scenarios = [
        evaluate_scenario(args.results, scenario, args.seeds, args.episodes, args.tuning_episodes)
        for scenario in args.scenarios
    ]
    (args.results / "evasion.json").write_text(json.dumps(scenarios, indent=1))
    (args.results / "evasion.md").write_text(render_markdown(scenarios))
    print(f"wrote {args.results / 'evasion.md'}")
    return 0


class EvasionStudy(Study):
    """scripted evasive attackers against Table 2's defenders: room above the rule"""

    name = "evasion"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The flags of ``evasion``."""
        parser.add_argument("--scenarios", nargs="+", default=["5v3", "6v4"], help="scenarios (<N>v<M>)")
        parser.add_argument("--seeds", type=int, default=3, help="Table 2 seeds 0..K-1 whose defenders are played")
        parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per pairing")
        parser.add_argument("--tuning-episodes", type=int, default=500, help="episodes per grid point")
        parser.add_argument("--results", type=Path, default=Path("results"), help="results folder (Table 2's runs)")

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status"""
        return run(args)
