"""
Aggregate the runs of the Table 2 grid: ``table2.md`` (ours beside the paper's values, t-tests) and training curves.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sb3_marl.experiments.grid import GRID, REFERENCE, REFERENCES, TRAINING_WINDOW, RunSpec
from sb3_marl.experiments.metrics import TABLE_METRICS, mean_curve, moving_average, read_episode_metrics
from sb3_marl.experiments.run_one import EPISODES_FILE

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

#: The two evaluations: key in ``result.json`` -> column title.
EVALUATIONS: dict[str, str] = {
    "training_eval": f"last {TRAINING_WINDOW} training episodes (paper)",
    "final_eval": "final model, deterministic, fixed seeds",
}

#: Significance level of the stars.
ALPHA = 0.05


def scale(metric: str) -> float:
    """:return: the factor from a stored value to the table's unit (MHR and MSR: fraction -> %)"""
    return 100.0 if metric in ("MHR", "MSR") else 1.0


@dataclass
class Cell:
    """
    Per-seed values of one (scenario, method) for one evaluation, in the table's units.

    :param values: metric -> one value per seed
    :param incomplete: seeds whose run had fewer training episodes than the window
    """

    values: dict[str, list[float]] = field(default_factory=dict)
    incomplete: int = 0

    def mean(self, metric: str) -> float:
        """:return: the mean over seeds (nan without data)"""
        data = self.values.get(metric, [])
        return float(np.mean(data)) if data else math.nan

    def std(self, metric: str) -> float:
        """:return: the sample standard deviation over seeds (nan with fewer than 2)"""
        data = self.values.get(metric, [])
        return float(np.std(data, ddof=1)) if len(data) > 1 else math.nan


def collect(results: Sequence[Mapping[str, Any]], evaluation: str) -> dict[tuple[str, str], Cell]:
    """
    :param results: ``result.json`` contents
    :param evaluation: ``training_eval`` or ``final_eval``
    :return: (scenario, paper name) -> the seeds' values
    """
    cells: dict[tuple[str, str], Cell] = {}
    for result in results:
        cell = cells.setdefault((str(result["scenario"]), str(result["paper_name"])), Cell())
        block = result.get(evaluation) or {}
        if evaluation == "training_eval" and not block.get("complete", True):
            cell.incomplete += 1
        for metric in TABLE_METRICS:
            value = block.get(metric)
            if isinstance(value, int | float) and math.isfinite(value):
                cell.values.setdefault(metric, []).append(float(value) * scale(metric))
    return cells


def ttest(a: Sequence[float], b: Sequence[float], equal_var: bool = True) -> tuple[float, float]:
    """
    Two-tailed two-sample t-test (``scipy.stats.ttest_ind``).

    :param a: one sample (MADDPG's seeds)
    :param b: the other (the best baseline's seeds)
    :param equal_var: Student's test (True, scipy's default) or Welch's
    :return: the t statistic and the p-value (nan with fewer than 2 values in a sample)
    """
    if len(a) < 2 or len(b) < 2:
        return math.nan, math.nan
    with warnings.catch_warnings():  # nearly identical samples (e.g. MSR 100% on every seed): scipy warns
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_ind(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_var=equal_var)
    return float(res.statistic), float(res.pvalue)


def best_baseline(cells: Mapping[str, Cell], reference: str = REFERENCE) -> str | None:
    """
    :param cells: paper name -> values, for one scenario and evaluation
    :param reference: the method tested against the others
    :return: the lowest-MHR method among the baselines, i.e. not a configuration of the reference method (a tuned
        MADDPG is not MADDPG's baseline); None if there is none with data
    """
    reference_label = GRID[reference].label if reference in GRID else reference
    baselines = {name: cell for name, cell in cells.items() if name != reference and GRID[name].label != reference_label}
    candidates = [(cell.mean("MHR"), name) for name, cell in baselines.items()]
    candidates = [(mhr, name) for mhr, name in candidates if not math.isnan(mhr)]
    return min(candidates)[1] if candidates else None


@dataclass
class Comparison:
    """
    :param baseline: the best baseline (lowest MHR)
    :param pvalues: metric -> p-value of MADDPG against it
    """

    baseline: str
    pvalues: dict[str, float]

    def star(self, metric: str) -> str:
        """:return: ``"*"`` when the difference is significant"""
        p = self.pvalues.get(metric, math.nan)
        return "*" if not math.isnan(p) and p < ALPHA else ""


def compare(cells: Mapping[str, Cell], reference: str = REFERENCE) -> Comparison | None:
    """
    :param cells: paper name -> values, for one scenario and evaluation
    :param reference: the method tested
    :return: the t-tests of the reference against the best baseline, per metric (None without both)
    """
    baseline = best_baseline(cells, reference)
    if baseline is None or reference not in cells:
        return None
    ref, base = cells[reference], cells[baseline]
    pvalues = {m: ttest(ref.values.get(m, []), base.values.get(m, []))[1] for m in TABLE_METRICS}
    return Comparison(baseline, pvalues)


def fmt(mean: float, std: float, metric: str, star: str = "") -> str:
    """:return: ``mean ± std`` (``%`` for rates; no std for one seed), ``n/a`` without data"""
    if math.isnan(mean):
        return "n/a"
    unit = "%" if metric in ("MHR", "MSR") else ""
    if math.isnan(std):
        return f"{mean:.2f}{unit}{star}"
    return f"{mean:.2f} ± {std:.2f}{unit}{star}"


def fmt_p(p: float) -> str:
    """:return: a p-value with its star"""
    if math.isnan(p):
        return "n/a"
    return f"{p:.3g}{'*' if p < ALPHA else ''}"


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


def plot_curves(
    runs: Sequence[tuple[RunSpec, Path]],
    scenarios: Sequence[str],
    out_dir: Path,
    window: int = TRAINING_WINDOW,
) -> list[Path]:
    """
    ``table2_<metric>.png``: the moving average over ``window`` training episodes against agent-steps, mean over seeds,
    one line per method, one subplot per scenario.

    :param runs: finished runs and their folders
    :param scenarios: scenarios (subplots)
    :param out_dir: where the PNGs go
    :param window: episodes of the moving average
    :return: the PNG paths
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = {}
    for spec, run_dir in runs:
        path = run_dir / EPISODES_FILE
        if path.is_file():
            frames[spec.name] = (spec, read_episode_metrics(path))
    paths = []
    for metric in TABLE_METRICS:
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), 4.0), squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            for name, row in GRID.items():
                curves = [
                    moving_average(frame, metric, window)
                    for spec, frame in frames.values()
                    if spec.scenario == scenario and spec.row.name == name and metric in frame
                ]
                x, y = mean_curve(curves)
                if len(x):
                    config = "" if row.config == "paper" else f" ({row.config})"
                    ax.plot(x, y * scale(metric), label=f"{row.label}{config}, {len(curves)} seed(s)")
            ax.set_title(scenario)
            ax.set_xlabel("agent-steps")
            ax.set_ylabel(f"{metric} (%)" if metric in ("MHR", "MSR") else metric)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        fig.suptitle(f"{metric}: moving average over {window} training episodes\nmean over seeds", fontsize=10)
        fig.tight_layout()
        path = Path(out_dir) / f"table2_{metric}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
