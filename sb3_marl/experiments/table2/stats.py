"""
Table 2's cells: the per-seed values of a (scenario, method) for one evaluation, the best baseline, the t-tests and
the ``mean ± std`` formatting (MHR and MSR in %) the defense studies' tables share.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import TRAINING_WINDOW
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.stats import ALPHA, ttest
from sb3_marl.experiments.table2.grid import GRID, REFERENCE

#: The two evaluations: key in ``result.json`` -> column title.
EVALUATIONS: dict[str, str] = {
    "training_eval": f"last {TRAINING_WINDOW} training episodes (paper)",
    "final_eval": "final model, deterministic, fixed seeds",
}


def scale(metric: str) -> float:
    """:return: the factor from a stored value to the table's unit (MHR and MSR: fraction -> %)"""
    return 100.0 if metric in ("MHR", "MSR") else 1.0


def metric_label(metric: str) -> str:
    """:return: the axis label of a metric in the table's unit"""
    return f"{metric} (%)" if metric in ("MHR", "MSR") else metric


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
