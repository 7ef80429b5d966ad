"""
Cross-play of the Table 3 team runs: do the learned teams hold up against opponents they did not train with?

For every finished team run (method, scenario, seed) of :mod:`sb3_marl.experiments.table3`:

- its defenders against rule attackers (the ``DefenseAttack`` game of Table 2), against its own attackers, and
  against the attackers of every other seed of the same method and scenario (mean over those seeds);
- its attackers against greedy-intercept defenders.

Every pairing is played deterministically on fixed seeds (:func:`sb3_marl.team_evaluation.evaluate_pairing`).
Each pairing's numbers are kept in ``<results>/crossplay/<pairing>.json``, so a second call only plays new pairings.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.grid import EVAL_SEED
from sb3_marl.experiments.run_one import write_json
from sb3_marl.experiments.table2 import fmt
from sb3_marl.experiments.table3 import PAPER_TABLE3, TEAM_ROWS, TeamRunSpec
from sb3_marl.team_evaluation import evaluate_pairing

#: The pairings, in table order: key -> column title.
PAIRINGS: dict[str, str] = {
    "def_vs_rule": "defenders vs rule attackers",
    "def_vs_own": "defenders vs own attackers",
    "def_vs_other": "defenders vs other seeds' attackers",
    "att_vs_greedy": "attackers vs greedy defenders",
}


def _play(cache: Path, key: str, env_id: str, attacker: Any, defender: Any, episodes: int) -> dict[str, Any]:
    path = cache / f"{key}.json"
    if path.is_file():
        data = json.loads(path.read_text())
        if isinstance(data, dict) and data.get("episodes") == episodes:
            return data
    summary = evaluate_pairing(env_id, str(attacker), str(defender), n_episodes=episodes, seed=EVAL_SEED)
    data = {k: summary.get(k) for k in ("env", "attacker", "defender", "episodes", "MAR", "MHR", "MSR")}
    write_json(path, data)
    return data


def crossplay(
    runs: Sequence[tuple[TeamRunSpec, Path, Mapping[str, Any]]], results: Path, episodes: int = 1000
) -> dict[tuple[str, str, int], dict[str, dict[str, float]]]:
    """
    :param runs: finished team runs: spec, folder, ``result.json``
    :param results: the results folder (``crossplay/`` cache inside)
    :param episodes: episodes per pairing
    :return: (method, scenario, seed) -> pairing -> {MHR, MSR, MAR} (``def_vs_other``: mean over the other seeds)
    """
    cache = Path(results) / "crossplay"
    cache.mkdir(parents=True, exist_ok=True)
    zips = {
        (spec.row.name, spec.scenario, spec.seed): {team: folder / rel for team, rel in result["model_paths"].items()}
        for spec, folder, result in runs
    }
    out: dict[tuple[str, str, int], dict[str, dict[str, float]]] = {}
    for (method, scenario, seed), own in zips.items():
        env_id = f"DefenseAttack-{scenario}-v0"
        tag = f"{method}_{scenario}_s{seed}"
        row: dict[str, dict[str, float]] = {
            "def_vs_rule": _play(cache, f"{tag}_def_vs_rule", env_id, "rule", own["defender"], episodes),
            "def_vs_own": _play(cache, f"{tag}_def_vs_own", env_id, own["attacker"], own["defender"], episodes),
            "att_vs_greedy": _play(cache, f"{tag}_att_vs_greedy", env_id, own["attacker"], "greedy", episodes),
        }
        others = [
            _play(cache, f"{tag}_def_vs_att_s{other_seed}", env_id, paths["attacker"], own["defender"], episodes)
            for (m, sc, other_seed), paths in zips.items()
            if m == method and sc == scenario and other_seed != seed
        ]
        if others:
            row["def_vs_other"] = {k: float(np.mean([o[k] for o in others])) for k in ("MAR", "MHR", "MSR")}
        out[(method, scenario, seed)] = row
    return out


def _cell(values: Sequence[float], metric: str) -> str:
    if not values:
        return "n/a"
    factor = 100.0 if metric in ("MHR", "MSR") else 1.0
    data = [v * factor for v in values]
    return fmt(float(np.mean(data)), float(np.std(data, ddof=1)) if len(data) > 1 else math.nan, metric)


def render_markdown(table: Mapping[tuple[str, str, int], Mapping[str, Mapping[str, float]]], episodes: int) -> str:
    """:return: the ``crossplay.md`` text (mean ± std over seeds of each pairing's MHR / MSR)"""
    lines = [
        "# Cross-play: Table 3's learned teams against other opponents",
        "",
        f"Each pairing: {episodes} episodes, deterministic policies, env copy k seeded {EVAL_SEED} + k. Mean ± std over "
        "seeds; MHR and MSR in %. Rule attackers play the `DefenseAttack` game (scripted, straight at the zone at full "
        "speed); learned attackers the `DefenseAttackTeams` game. **paper MSR** = the paper's Table 3 MSR of the same "
        "algorithm (MADDPG/MADDPG or DDPG/DDPG, for paper and tuned configurations alike) with learned attackers "
        "(the bar: defenders trained against learned attackers should hold rule attackers "
        "to at most it).",
        "",
        "| At v Df | method | seeds | " + " | ".join(f"MHR {t} | MSR {t}" for t in PAIRINGS.values()) + " | paper MSR |",
        "|---|---|---|" + "---|---|" * len(PAIRINGS) + "---|",
    ]
    keys = sorted({(method, scenario) for method, scenario, _ in table}, key=lambda k: (list(TEAM_ROWS).index(k[0]), k[1]))
    for method, scenario in keys:
        seeds = sorted(seed for m, sc, seed in table if m == method and sc == scenario)
        rows = [table[(method, scenario, seed)] for seed in seeds]
        columns = []
        for pairing in PAIRINGS:
            for metric in ("MHR", "MSR"):
                columns.append(_cell([r[pairing][metric] for r in rows if pairing in r], metric))
        row = TEAM_ROWS[method]
        # The bar is the paper's row of the same algorithm (MADDPG/MADDPG, DDPG/DDPG) whatever the configuration.
        paper = PAPER_TABLE3.get(scenario, {}).get(row.label.lower(), {}).get("learned", {}).get("MSR")
        paper_text = f"{paper[0]:.2f}%" if paper is not None else "n/a"
        lines.append(
            f"| {scenario} | {row.label}/{row.label} ({row.config}) | {len(seeds)} | "
            + " | ".join(columns)
            + f" | {paper_text} |"
        )
    lines += ["", "Per-pairing numbers: `crossplay/<method>_<scenario>_s<seed>_<pairing>.json`."]
    return "\n".join(lines) + "\n"
