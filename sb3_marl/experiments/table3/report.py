"""
``table3.md``: the team runs (learned attackers) beside the Table 2 runs of the same method, scenario and seed (rule
attackers), with the paper's values; the t-test is the paper's: learned attackers against rule attackers, per method,
scenario and metric (two-tailed ``ttest_ind``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core.grid import TRAINING_WINDOW
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.stats import ALPHA, ttest
from sb3_marl.experiments.table2.grid import SCENARIOS
from sb3_marl.experiments.table2.stats import EVALUATIONS, Cell, collect, fmt, fmt_p
from sb3_marl.experiments.table3.former import former_notes
from sb3_marl.experiments.table3.grid import table2_method
from sb3_marl.experiments.table3.rows import TEAM_ROWS

#: Table 3 of the paper (SPEC 3.1): scenario -> method -> attackers (``rule`` / ``learned``) -> metric -> (mean, std).
PAPER_TABLE3: dict[str, dict[str, dict[str, dict[str, tuple[float, float]]]]] = {
    "2v2": {
        "ddpg": {
            "rule": {"MAR": (58.64, 3.27), "MHR": (1.97, 0.21), "MSR": (3.86, 3.27)},
            "learned": {"MAR": (10.07, 0.59), "MHR": (0.83, 0.22), "MSR": (1.63, 0.47)},
        },
        "maddpg": {
            "rule": {"MAR": (62.24, 0.95), "MHR": (0.16, 0.02), "MSR": (0.33, 0.40)},
            "learned": {"MAR": (10.47, 0.62), "MHR": (0.16, 0.20), "MSR": (0.76, 1.01)},
        },
    },
    "3v2": {
        "ddpg": {
            "rule": {"MAR": (71.22, 1.02), "MHR": (3.57, 0.34), "MSR": (8.86, 0.85)},
            "learned": {"MAR": (12.53, 2.61), "MHR": (4.11, 1.89), "MSR": (11.83, 5.45)},
        },
        "maddpg": {
            "rule": {"MAR": (79.36, 2.74), "MHR": (2.32, 0.31), "MSR": (6.16, 0.65)},
            "learned": {"MAR": (14.29, 2.56), "MHR": (2.87, 1.92), "MSR": (8.40, 5.71)},
        },
    },
    "5v3": {
        "ddpg": {
            "rule": {"MAR": (122.59, 15.64), "MHR": (10.52, 2.54), "MSR": (40.09, 8.35)},
            "learned": {"MAR": (65.42, 12.27), "MHR": (9.67, 3.31), "MSR": (39.26, 12.06)},
        },
        "maddpg": {
            "rule": {"MAR": (140.96, 3.33), "MHR": (7.54, 0.91), "MSR": (30.66, 1.99)},
            "learned": {"MAR": (61.47, 6.39), "MHR": (11.43, 1.20), "MSR": (47.60, 4.38)},
        },
    },
    "6v4": {
        "ddpg": {
            "rule": {"MAR": (185.84, 10.73), "MHR": (10.71, 1.13), "MSR": (45.66, 3.94)},
            "learned": {"MAR": (150.99, 15.36), "MHR": (8.17, 2.70), "MSR": (45.67, 3.94)},
        },
        "maddpg": {
            "rule": {"MAR": (242.06, 9.74), "MHR": (6.81, 0.67), "MSR": (31.80, 1.52)},
            "learned": {"MAR": (136.85, 18.84), "MHR": (11.51, 2.78), "MSR": (53.20, 13.05)},
        },
    },
}

#: The paper's significant differences (its stars on the learned rows).
PAPER_STARS: dict[tuple[str, str], tuple[str, ...]] = {
    **{(sc, "ddpg"): ("MAR",) for sc in SCENARIOS},
    ("2v2", "maddpg"): ("MAR",),
    ("3v2", "maddpg"): ("MAR",),
    ("5v3", "maddpg"): ("MAR", "MHR", "MSR"),
    ("6v4", "maddpg"): ("MAR", "MHR", "MSR"),
}


def _paper(scenario: str, method: str, attackers: str, metric: str) -> str:
    value = PAPER_TABLE3.get(scenario, {}).get(method, {}).get(attackers, {}).get(metric)
    if value is None:
        return "n/a"
    star = "*" if attackers == "learned" and metric in PAPER_STARS.get((scenario, method), ()) else ""
    return fmt(value[0], value[1], metric, star)


def render_markdown(
    learned: Sequence[Mapping[str, Any]],
    rule: Sequence[Mapping[str, Any]],
    scenarios: Sequence[str],
    methods: Sequence[str],
    pending: int = 0,
) -> str:
    """
    :param learned: ``result.json`` of the team runs
    :param rule: ``result.json`` of the Table 2 runs (rule attackers)
    :param scenarios: scenarios in table order
    :param methods: methods (``ddpg``, ``maddpg``, ``maddpg_tuned``)
    :param pending: team runs without a result yet
    :return: the ``table3.md`` text
    """
    cells = {
        (kind, evaluation): collect(results, evaluation)
        for kind, results in (("learned", learned), ("rule", rule))
        for evaluation in EVALUATIONS
    }
    seeds = sorted({int(r["seed"]) for r in learned})
    lines = [
        "# Table 3: learned attackers vs learned defenders",
        "",
        f"{len(learned)} team runs (seeds {seeds}) beside {len(rule)} Table 2 runs of the same methods (rule attackers).",
        "Both teams learn with the same method (SPEC 3.5). Ours: mean ± std over seeds; MHR and MSR in %. "
        f"**train** = the last {TRAINING_WINDOW} training episodes (the paper's evaluation); **eval** = the final "
        "models, deterministic, fixed seeds. MAR sums the rewards of every trained agent (eq. 29): defenders only in "
        "the rule rows, attackers and defenders in the learned rows. "
        f"`*` = p < {ALPHA}, two-tailed `scipy.stats.ttest_ind` of the learned-attacker row against the rule row.",
        "",
        "| At v Df | At Pol | Df Pol | config | seeds | MAR train | MHR train | MSR train | MAR eval | MHR eval | MSR eval "
        "| MAR paper | MHR paper | MSR paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    tests: list[str] = []
    not_run: list[str] = []
    for method in methods:
        row = TEAM_ROWS[method]
        for scenario in scenarios:
            ran = any((scenario, method) in cells[("learned", evaluation)] for evaluation in EVALUATIONS)
            if not ran and row.config != "paper":  # a variant row not run in this scenario: listed in the notes
                not_run.append(f"`{method}` {scenario}")
                continue
            pvalues: dict[tuple[str, str], float] = {}
            for evaluation in EVALUATIONS:
                a = cells[("learned", evaluation)].get((scenario, method), Cell())
                b = cells[("rule", evaluation)].get((scenario, method), Cell())
                for metric in TABLE_METRICS:
                    pvalues[(evaluation, metric)] = ttest(a.values.get(metric, []), b.values.get(metric, []))[1]
            for kind in ("rule", "learned"):
                columns: list[str] = []
                n_seeds = 0
                for evaluation in EVALUATIONS:
                    cell = cells[(kind, evaluation)].get((scenario, method), Cell())
                    n_seeds = max(n_seeds, len(cell.values.get("MHR", [])))
                    for metric in TABLE_METRICS:
                        p = pvalues[(evaluation, metric)]
                        star = "*" if kind == "learned" and not math.isnan(p) and p < ALPHA else ""
                        columns.append(fmt(cell.mean(metric), cell.std(metric), metric, star))
                paper_method = method if row.config == "paper" else ""  # tuned rows have no paper values
                paper = [_paper(scenario, paper_method, kind, m) for m in TABLE_METRICS]
                attackers = "Rule" if kind == "rule" else row.label
                lines.append(
                    f"| {scenario} | {attackers} | {row.label} | {row.config} | {n_seeds} | "
                    + " | ".join(columns + paper)
                    + " |"
                )
            for evaluation in EVALUATIONS:
                ps = " | ".join(fmt_p(pvalues[(evaluation, m)]) for m in TABLE_METRICS)
                tests.append(f"| {scenario} | {row.label} ({row.config}) | {evaluation} | {ps} |")
    lines += [
        "",
        "## t-tests: learned attackers vs rule attackers (same method, scenario)",
        "",
        "| At v Df | method | evaluation | p MAR | p MHR | p MSR |",
        "|---|---|---|---|---|---|",
        *tests,
        "",
        "## Notes",
        "",
    ]
    for method in methods:
        row = TEAM_ROWS[method]
        lines.append(
            f"- {row.label}/{row.label} ({row.config}): {row.note}; rule row = Table 2's `{table2_method(method)}` runs."
        )
    lines += [f"- {note}" for note in former_notes(learned)]
    if pending:
        lines.append(f"- {pending} team run(s) of the grid have no result yet (failed or not run).")
    if not_run:
        lines.append(f"- No team run yet, so no rows: {', '.join(not_run)}.")
    lines.append("- Paper values: SPEC 3.1, Table 3 (stars as in the paper); tuned rows have no paper values.")
    return "\n".join(lines) + "\n"


def write_summary_json(path: Path, learned: Sequence[Mapping[str, Any]]) -> None:
    """Write the per-run final numbers (for scripts)."""
    rows = [
        {k: r.get(k) for k in ("paper_name", "scenario", "seed", "timesteps", "training_eval", "final_eval")} for r in learned
    ]
    path.write_text(json.dumps(rows, indent=2, sort_keys=True, default=str) + "\n")
