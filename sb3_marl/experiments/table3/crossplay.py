"""
Cross-play of the Table 3 team runs: do the learned teams hold up against opponents they did not train with?

For every finished team run (method, scenario, seed) of :mod:`sb3_marl.experiments.table3`:

- its defenders against rule attackers (the ``DefenseAttack`` game of Table 2), against its own attackers, and
  against the attackers of every other seed of the same method and scenario (mean over those seeds);
- its attackers against greedy-intercept defenders.

Every pairing is played deterministically on fixed seeds (:func:`sb3_marl.team_evaluation.evaluate_pairing`).
Each pairing's numbers are kept in ``<results>/crossplay/<pairing>.json``, so a second call only plays new pairings.

``--deterministic-action softmax|argmax`` makes every MADDPG zip act with that deterministic action (as
``reevaluate`` does; it does not change training); by default each zip acts with its own (``policy_kwargs``). Each
JSON records the action of every zip that played (``deterministic_action``: team -> action); an overridden action's
JSONs carry it as a suffix (``<pairing>_argmax.json``), so evaluations of the same run with other actions are all kept,
and ``crossplay.md`` has a row per run group and action variant found.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.run_base import write_json
from sb3_marl.experiments.table2.stats import fmt
from sb3_marl.experiments.table3.grid import TeamRunSpec
from sb3_marl.experiments.table3.report import PAPER_TABLE3
from sb3_marl.experiments.table3.rows import TEAM_ROWS
from sb3_marl.maddpg.policies import DETERMINISTIC_ACTIONS
from sb3_marl.team_evaluation import evaluate_pairing

#: The pairings, in table order: key -> column title.
PAIRINGS: dict[str, str] = {
    "def_vs_rule": "defenders vs rule attackers",
    "def_vs_own": "defenders vs own attackers",
    "def_vs_other": "defenders vs other seeds' attackers",
    "att_vs_greedy": "attackers vs greedy defenders",
}


#: The action variants of a cross-play: ``None`` = each zip's own deterministic action, else the override.
ACTION_VARIANTS: tuple[str | None, ...] = (None, *DETERMINISTIC_ACTIONS)


def json_name(key: str, deterministic_action: str | None = None) -> str:
    """:return: the cache file of a pairing: ``<key>.json`` (each zip's own action) or ``<key>_<action>.json``"""
    return f"{key}.json" if deterministic_action is None else f"{key}_{deterministic_action}.json"


def _play(
    cache: Path,
    key: str,
    env_id: str,
    attacker: Any,
    defender: Any,
    episodes: int,
    deterministic_action: str | None = None,
    play: bool = True,
) -> dict[str, Any] | None:
    path = cache / json_name(key, deterministic_action)
    if path.is_file():
        data = json.loads(path.read_text())
        # a file without the actions it was played with (older code) is played again
        if isinstance(data, dict) and data.get("episodes") == episodes and "deterministic_action" in data:
            return data
    if not play:
        return None
    summary = evaluate_pairing(
        env_id, str(attacker), str(defender), n_episodes=episodes, seed=EVAL_SEED, deterministic_action=deterministic_action
    )
    keys = ("env", "attacker", "defender", "episodes", "MAR", "MHR", "MSR", "deterministic_action")
    data = {k: summary.get(k) for k in keys}
    data["deterministic_action_override"] = deterministic_action
    write_json(path, data)
    return data


def crossplay(
    runs: Sequence[tuple[TeamRunSpec, Path, Mapping[str, Any]]],
    results: Path,
    episodes: int = 1000,
    deterministic_action: str | None = None,
    play: bool = True,
) -> dict[tuple[str, str, int], dict[str, dict[str, Any]]]:
    """
    :param runs: finished team runs: spec, folder, ``result.json``
    :param results: the results folder (``crossplay/`` cache inside)
    :param episodes: episodes per pairing
    :param deterministic_action: the deterministic action of every MADDPG zip (``None``: each zip's own)
    :param play: False to only read pairings played before (a run without any is left out)
    :return: (method, scenario, seed) -> pairing -> {MHR, MSR, MAR, deterministic_action (team -> action)}
        (``def_vs_other``: mean over the other seeds)
    """
    cache = Path(results) / "crossplay"
    cache.mkdir(parents=True, exist_ok=True)
    zips = {
        (spec.row.name, spec.scenario, spec.seed): {team: folder / rel for team, rel in result["model_paths"].items()}
        for spec, folder, result in runs
    }
    out: dict[tuple[str, str, int], dict[str, dict[str, Any]]] = {}
    for (method, scenario, seed), own in zips.items():
        env_id = f"DefenseAttack-{scenario}-v0"
        tag = f"{method}_{scenario}_s{seed}"

        def play_one(key: str, attacker: Any, defender: Any, tag: str = tag, env_id: str = env_id) -> dict[str, Any] | None:
            return _play(cache, f"{tag}_{key}", env_id, attacker, defender, episodes, deterministic_action, play)

        played = {
            "def_vs_rule": play_one("def_vs_rule", "rule", own["defender"]),
            "def_vs_own": play_one("def_vs_own", own["attacker"], own["defender"]),
            "att_vs_greedy": play_one("att_vs_greedy", own["attacker"], "greedy"),
        }
        row = {pairing: data for pairing, data in played.items() if data is not None}
        others = [
            data
            for (m, sc, other_seed), paths in zips.items()
            if m == method and sc == scenario and other_seed != seed
            for data in [play_one(f"def_vs_att_s{other_seed}", paths["attacker"], own["defender"])]
            if data is not None
        ]
        if others:
            row["def_vs_other"] = {k: float(np.mean([o[k] for o in others])) for k in ("MAR", "MHR", "MSR")}
            row["def_vs_other"]["deterministic_action"] = _merged_actions(others)
        if row:
            out[(method, scenario, seed)] = row
    return out


def _merged_actions(pairings: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """:return: team -> the deterministic action(s) its zips used over some pairings (``a/b`` if they differ)"""
    found: dict[str, set[str]] = {}
    for data in pairings:
        for team, action in (data.get("deterministic_action") or {}).items():
            found.setdefault(team, set()).add(str(action))
    return {team: "/".join(sorted(actions)) for team, actions in sorted(found.items())}


def variant_label(rows: Sequence[Mapping[str, Mapping[str, Any]]], deterministic_action: str | None) -> str:
    """:return: the ``det. action`` cell of a row group: the override, or ``own: <the actions the zips used>``"""
    if deterministic_action is not None:
        return deterministic_action
    used = _merged_actions([pairing for row in rows for pairing in row.values()])
    return "own: " + (", ".join(f"{team} {action}" for team, action in used.items()) or "n/a")


def _cell(values: Sequence[float], metric: str) -> str:
    if not values:
        return "n/a"
    factor = 100.0 if metric in ("MHR", "MSR") else 1.0
    data = [v * factor for v in values]
    return fmt(float(np.mean(data)), float(np.std(data, ddof=1)) if len(data) > 1 else math.nan, metric)


def own_minus_rule(rows: Sequence[Mapping[str, Mapping[str, Any]]]) -> tuple[str, str]:
    """
    Bar 1's strict reading: per seed, the MHR of the run's own learned attackers minus that of rule attackers, both
    against the run's final defenders.

    :param rows: one cross-play row per seed
    :return: the cells ``mean ± std`` of the difference (percentage points) and the two-tailed p of
        ``scipy.stats.ttest_rel`` over the seeds (``n/a`` with fewer than two seeds or no spread)
    """
    from scipy import stats

    pairs = [(r["def_vs_own"]["MHR"], r["def_vs_rule"]["MHR"]) for r in rows if "def_vs_own" in r and "def_vs_rule" in r]
    if not pairs:
        return "n/a", "n/a"
    diff = [100.0 * (own - rule) for own, rule in pairs]
    spread = float(np.std(diff, ddof=1)) if len(diff) > 1 else math.nan
    cell = f"{np.mean(diff):+.2f}" + (f" ± {spread:.2f}" if not math.isnan(spread) else "") + " pp"
    if len(pairs) < 2 or not spread > 0:
        return cell, "n/a"
    own, rule = zip(*pairs, strict=True)
    return cell, f"{float(stats.ttest_rel(own, rule).pvalue):.3g}"


def render_markdown(
    table: Mapping[tuple[str, str, int], Mapping[str, Mapping[str, Any]]],
    episodes: int,
    variants: Mapping[str | None, Mapping[tuple[str, str, int], Mapping[str, Mapping[str, Any]]]] | None = None,
) -> str:
    """
    :param table: a cross-play (:func:`crossplay`) with each zip's own deterministic action
    :param episodes: episodes per pairing
    :param variants: instead of ``table``: action variant (``None`` = each zip's own, ``softmax``, ``argmax``) -> its
        cross-play
    :return: the ``crossplay.md`` text (mean ± std over seeds of each pairing's MHR / MSR, a row per method, scenario
        and action variant)
    """
    variants = {None: table} if variants is None else variants
    lines = [
        "# Cross-play: Table 3's learned teams against other opponents",
        "",
        f"Each pairing: {episodes} episodes, deterministic policies, env copy k seeded {EVAL_SEED} + k. Mean ± std over "
        "seeds; MHR and MSR in %. Rule attackers play the `DefenseAttack` game (scripted, straight at the zone at full "
        "speed); learned attackers the `DefenseAttackTeams` game. **paper MSR** = the paper's Table 3 MSR of the same "
        "algorithm (MADDPG/MADDPG or DDPG/DDPG, for paper and tuned configurations alike) with learned attackers "
        "(the bar: defenders trained against learned attackers should hold rule attackers "
        "to at most it). **own - rule** = per seed, MHR of the run's own attackers minus MHR of rule attackers against "
        "the same final defenders (bar 1's strict reading), mean ± std over seeds in percentage points, with the "
        "two-tailed p of `scipy.stats.ttest_rel` over the seeds.",
        "",
        "| At v Df | method | det. action | seeds | "
        + " | ".join(f"MHR {t} | MSR {t}" for t in PAIRINGS.values())
        + " | paper MSR | MHR own - rule | p (paired) |",
        "|---|---|---|---|" + "---|---|" * len(PAIRINGS) + "---|---|---|",
    ]
    order = list(ACTION_VARIANTS)
    keys = sorted(
        {(method, scenario, variant) for variant, cells in variants.items() for method, scenario, _ in cells},
        key=lambda k: (list(TEAM_ROWS).index(k[0]), k[1], order.index(k[2]) if k[2] in order else len(order)),
    )
    for method, scenario, variant in keys:
        cells = variants[variant]
        seeds = sorted(seed for m, sc, seed in cells if m == method and sc == scenario)
        rows = [cells[(method, scenario, seed)] for seed in seeds]
        columns = []
        for pairing in PAIRINGS:
            for metric in ("MHR", "MSR"):
                columns.append(_cell([r[pairing][metric] for r in rows if pairing in r], metric))
        row = TEAM_ROWS[method]
        # The bar is the paper's row of the same algorithm (MADDPG/MADDPG, DDPG/DDPG) whatever the configuration.
        paper = PAPER_TABLE3.get(scenario, {}).get(row.label.lower(), {}).get("learned", {}).get("MSR")
        paper_text = f"{paper[0]:.2f}%" if paper is not None else "n/a"
        lines.append(
            f"| {scenario} | {row.label}/{row.label} ({row.config}) | {variant_label(rows, variant)} | {len(seeds)} | "
            + " | ".join(columns)
            + f" | {paper_text} | "
            + " | ".join(own_minus_rule(rows))
            + " |"
        )
    lines += [
        "",
        "**det. action**: the deterministic action of the MADDPG policies (`own`: each zip's `policy_kwargs`, the actions "
        "used are listed; `softmax` / `argmax`: set for every zip with `crossplay --deterministic-action`).",
        "Per-pairing numbers: `crossplay/<method>_<scenario>_s<seed>_<pairing>[_<action>].json`.",
    ]
    return "\n".join(lines) + "\n"
