"""``table2.md``: ours beside the paper's values, with the t-tests of MADDPG against the best baseline."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import TRAINING_WINDOW
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.stats import ALPHA
from sb3_marl.experiments.table2.grid import GRID, REFERENCE, REFERENCES
from sb3_marl.experiments.table2.stats import EVALUATIONS, Cell, Comparison, collect, compare, fmt, fmt_p

#: Table 2 of the paper (SPEC 3.1), rule-based attackers: scenario -> paper name -> metric -> (mean, std);
#: MHR and MSR in %. The paper stars every MADDPG value (p < 0.05 against the best baseline).
PAPER_TABLE2: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "2v2": {
        "ac": {"MAR": (-53.23, 0.52), "MHR": (67.86, 0.62), "MSR": (87.87, 1.18)},
        "iql": {"MAR": (43.13, 2.32), "MHR": (6.13, 1.81), "MSR": (10.83, 3.11)},
        "vdn": {"MAR": (47.91, 3.18), "MHR": (4.47, 1.18), "MSR": (8.43, 3.47)},
        "ddpg": {"MAR": (58.64, 3.27), "MHR": (1.97, 0.21), "MSR": (3.86, 3.27)},
        "maddpg": {"MAR": (62.24, 0.95), "MHR": (0.16, 0.02), "MSR": (0.33, 0.40)},
    },
    "3v2": {
        "ac": {"MAR": (-82.46, 1.27), "MHR": (69.21, 0.64), "MSR": (95.66, 0.31)},
        "iql": {"MAR": (55.82, 5.35), "MHR": (9.15, 1.58), "MSR": (23.03, 3.82)},
        "vdn": {"MAR": (59.74, 4.85), "MHR": (10.88, 2.36), "MSR": (26.40, 4.94)},
        "ddpg": {"MAR": (71.22, 1.02), "MHR": (3.57, 0.34), "MSR": (8.86, 0.85)},
        "maddpg": {"MAR": (79.36, 2.74), "MHR": (2.32, 0.31), "MSR": (6.16, 0.65)},
    },
    "5v3": {
        "ac": {"MAR": (-146.36, 2.16), "MHR": (58.10, 0.03), "MSR": (97.50, 0.43)},
        "iql": {"MAR": (36.12, 9.37), "MHR": (25.84, 1.60), "MSR": (72.37, 1.92)},
        "vdn": {"MAR": (75.63, 7.40), "MHR": (19.09, 1.30), "MSR": (60.73, 2.24)},
        "ddpg": {"MAR": (122.59, 15.64), "MHR": (10.52, 2.54), "MSR": (40.09, 8.35)},
        "maddpg": {"MAR": (140.96, 3.33), "MHR": (7.54, 0.91), "MSR": (30.66, 1.99)},
    },
    "6v4": {
        "ac": {"MAR": (-130.77, 5.01), "MHR": (46.61, 0.68), "MSR": (94.66, 0.73)},
        "iql": {"MAR": (50.95, 7.76), "MHR": (26.97, 1.08), "MSR": (79.06, 0.73)},
        "vdn": {"MAR": (74.10, 47.01), "MHR": (24.92, 5.71), "MSR": (75.20, 7.17)},
        "ddpg": {"MAR": (185.84, 10.73), "MHR": (10.71, 1.13), "MSR": (45.66, 3.94)},
        "maddpg": {"MAR": (242.06, 9.74), "MHR": (6.81, 0.67), "MSR": (31.80, 1.52)},
    },
}


def paper_cell(scenario: str, name: str, metric: str) -> str:
    """:return: the paper's value, starred as in the paper (MADDPG)"""
    value = PAPER_TABLE2.get(scenario, {}).get(name, {}).get(metric)
    if value is None:
        return "n/a"
    return fmt(value[0], value[1], metric, "*" if name == REFERENCE else "")


def render_markdown(
    results: Sequence[Mapping[str, Any]],
    scenarios: Sequence[str],
    names: Sequence[str],
    missing: Sequence[str] = (),
    pending: int = 0,
) -> str:
    """
    :param results: ``result.json`` contents
    :param scenarios: scenarios in table order
    :param names: paper names requested
    :param missing: paper names whose algorithm is not registered (not run)
    :param pending: runs of the grid without a result yet
    :return: the ``table2.md`` text
    """
    cells = {evaluation: collect(results, evaluation) for evaluation in EVALUATIONS}
    # MADDPG is tested against the best baseline of the same configuration (paper against paper, tuned against
    # tuned), so that a row's star compares methods, not hyperparameters or observations.
    comparisons: dict[tuple[str, str, str], Comparison | None] = {}
    for evaluation, by_key in cells.items():
        for scenario in scenarios:
            for config, reference in REFERENCES.items():
                per_name = {
                    name: cell for (sc, name), cell in by_key.items() if sc == scenario and GRID[name].config == config
                }
                comparisons[(evaluation, scenario, config)] = compare(per_name, reference)
    order = [name for name in GRID if name in names]
    seeds = sorted({int(r["seed"]) for r in results})
    steps = sorted({int(r["timesteps"]) for r in results})
    steps_text = str(steps) if len(steps) <= 4 else f"{steps[0]}..{steps[-1]}"
    lines = [
        "# Table 2: rule-based attackers vs learned defenders",
        "",
        f"{len(results)} runs; seeds {seeds}; agent-steps per run: {steps_text}.",
        f"Ours: mean ± std over seeds (sample std; none with one seed). MHR and MSR in %. "
        f"**train** = mean of the last {TRAINING_WINDOW} training episodes (the paper's evaluation); "
        "**eval** = the final model, deterministic, on fixed seeds (copy k seeded 10000 + k). "
        f"`*` = p < {ALPHA} (two-tailed `scipy.stats.ttest_ind` of MADDPG against the best baseline of the same "
        "config, the non-MADDPG row with the lowest MHR, per evaluation).",
        "",
        "| At v Df | Df Pol | config | seeds | MAR train | MHR train | MSR train | MAR eval | MHR eval | MSR eval "
        "| MAR paper | MHR paper | MSR paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scenario in scenarios:
        for name in order:
            row = GRID[name]
            columns: list[str] = []
            n_seeds = 0
            for evaluation in EVALUATIONS:
                cell = cells[evaluation].get((scenario, name), Cell())
                n_seeds = max(n_seeds, len(cell.values.get("MHR", [])))
                comparison = comparisons.get((evaluation, scenario, row.config))
                row_reference = REFERENCES.get(row.config)
                for metric in TABLE_METRICS:
                    star = comparison.star(metric) if comparison is not None and name == row_reference else ""
                    columns.append(fmt(cell.mean(metric), cell.std(metric), metric, star))
            incomplete = cells["training_eval"].get((scenario, name), Cell()).incomplete
            seeds_text = f"{n_seeds}" + (f" ({incomplete} short†)" if incomplete else "")
            paper = [paper_cell(scenario, name, metric) for metric in TABLE_METRICS]
            lines.append(f"| {scenario} | {row.label} | {row.config} | {seeds_text} | " + " | ".join(columns + paper) + " |")
    lines += [
        "",
        "## t-tests: MADDPG vs the best baseline of the same config",
        "",
        "| At v Df | config | evaluation | best baseline | p MAR | p MHR | p MSR |",
        "|---|---|---|---|---|---|---|",
    ]
    configs = [config for config in REFERENCES if any(GRID[name].config == config for name in order)]
    for scenario in scenarios:
        for config in configs:
            for evaluation in EVALUATIONS:
                comparison = comparisons[(evaluation, scenario, config)]
                if comparison is None:
                    lines.append(f"| {scenario} | {config} | {evaluation} | n/a | n/a | n/a | n/a |")
                    continue
                ps = " | ".join(fmt_p(comparison.pvalues[m]) for m in TABLE_METRICS)
                lines.append(f"| {scenario} | {config} | {evaluation} | {GRID[comparison.baseline].label} | {ps} |")
    lines += deterministic_action_section(results, scenarios, order)
    notes = ["", "## Notes", ""]
    notes.append(
        f"- † short: the run had fewer than {TRAINING_WINDOW} training episodes; its train numbers are over all of them."
    )
    for name in order:
        notes.append(f"- {GRID[name].label} = `--algo {GRID[name].algo}` ({GRID[name].config}): {GRID[name].note}.")
    if missing:
        labels = ", ".join(GRID[name].label for name in missing)
        notes.append(f"- Not run (algorithm not registered): {labels}.")
    if pending:
        notes.append(f"- {pending} run(s) of the grid have no result yet (failed or not run).")
    notes.append("- Paper values: SPEC 3.1, Table 2 (the paper stars every MADDPG value).")
    return "\n".join(lines + notes) + "\n"


def _mean_std_cell(values: Sequence[float], metric: str) -> str:
    """:return: :func:`fmt` of the values' mean and sample std (``n/a`` without values)"""
    if not values:
        return "n/a"
    std = float(np.std(values, ddof=1)) if len(values) > 1 else math.nan
    return fmt(float(np.mean(values)), std, metric)


def deterministic_action_section(
    results: Sequence[Mapping[str, Any]], scenarios: Sequence[str], order: Sequence[str]
) -> list[str]:
    """
    :param results: ``result.json`` contents
    :param scenarios: scenarios in table order
    :param order: paper names in table order
    :return: the lines of a table of the deterministic evaluation per MADDPG action (``final_eval_by_action``, written
        by ``experiments reevaluate``), empty if no run has more than one
    """
    by_key: dict[tuple[str, str], dict[str, dict[str, list[float]]]] = {}
    for result in results:
        evaluations = result.get("final_eval_by_action") or {}
        if len(evaluations) < 2:
            continue
        cell = by_key.setdefault((str(result.get("scenario")), str(result.get("paper_name"))), {})
        for action, evaluation in evaluations.items():
            for metric in ("MHR", "MSR"):
                cell.setdefault(action, {}).setdefault(metric, []).append(float(evaluation[metric]))
    if not by_key:
        return []
    actions = sorted({action for cell in by_key.values() for action in cell})
    lines = [
        "",
        "## Deterministic evaluation per MADDPG action",
        "",
        "The same trained models, evaluated with each deterministic action (`experiments reevaluate`): `softmax` is "
        "softmax(logits) (SPEC 0.2), `argmax` the one-hot of the largest logit; the **eval** columns above use the "
        "row's configured action. Mean ± std over seeds, in %.",
        "",
        "| At v Df | row | seeds | " + " | ".join(f"{a} MHR | {a} MSR" for a in actions) + " |",
        "|---|---|---|" + "---|---|" * len(actions),
    ]
    for scenario in scenarios:
        for name in order:
            if (scenario, name) not in by_key:
                continue
            found = by_key[(scenario, name)]
            n = min(len(values) for per_metric in found.values() for values in per_metric.values())
            values = [
                _mean_std_cell([100 * v for v in found.get(a, {}).get(m, [])], m) for a in actions for m in ("MHR", "MSR")
            ]
            lines.append(f"| {scenario} | {GRID[name].label} {GRID[name].config} | {n} | " + " | ".join(values) + " |")
    return lines
