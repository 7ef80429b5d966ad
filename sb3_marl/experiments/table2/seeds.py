"""
``table2_seeds.md``: Table 2 over training seeds. Per (row, scenario), each seed's final deterministic evaluation on
fixed episodes (``final_eval`` of its ``result.json``), then the mean, the sample std, the worst seed and the share of
seeds below the paper's row, beside the paper's mean ± std.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import RunSpec
from sb3_marl.experiments.core.stats import sample_std, share_below
from sb3_marl.experiments.table2.grid import GRID, REFERENCE, TABLE2_ALGOS
from sb3_marl.experiments.table2.report import PAPER_TABLE2
from sb3_marl.experiments.table2.stats import scale

#: The metrics of the spread (lower is better for both).
SPREAD_METRICS: tuple[str, ...] = ("MHR", "MSR")

_PAPER_BY_LABEL = {GRID[name].label: name for name in TABLE2_ALGOS}
#: Our row -> the paper's row it is held against: the paper's row of the same method (MADDPG tuned against the paper's
#: MADDPG, DDPG tuned against DDPG, ...); a method the paper does not have (IPPO, MAPPO) against the paper's MADDPG.
PAPER_ROW: dict[str, str] = {name: _PAPER_BY_LABEL.get(row.label, REFERENCE) for name, row in GRID.items()}


def paper_value(scenario: str, name: str, metric: str) -> tuple[float, float] | None:
    """
    :param scenario: ``2v2`` ... ``6v4``
    :param name: our row (a key of :data:`~sb3_marl.experiments.table2.grid.GRID`)
    :param metric: ``MHR`` or ``MSR``
    :return: the paper's (mean, std) in % of the row :data:`PAPER_ROW` holds it against, None if the paper has none
    """
    return PAPER_TABLE2.get(scenario, {}).get(PAPER_ROW.get(name, REFERENCE), {}).get(metric)


def beats_paper_row(scenario: str, name: str, values: Mapping[str, float]) -> bool | None:
    """
    :param scenario: ``2v2`` ... ``6v4``
    :param name: our row
    :param values: ``MHR`` / ``MSR`` -> the value in %
    :return: whether every metric is strictly below the paper's mean of the row :data:`PAPER_ROW` holds it against
        (None without a paper value)
    """
    bounds = [paper_value(scenario, name, metric) for metric in SPREAD_METRICS]
    if any(bound is None for bound in bounds):
        return None
    return all(values[m] < bound[0] for m, bound in zip(SPREAD_METRICS, bounds, strict=True) if bound is not None)


def _number(value: Any) -> float | None:
    """:return: a finite number, else None (a ``result.json`` is read as untrusted data)"""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _integer(value: Any) -> int | None:
    """:return: an integer, else None"""
    return value if isinstance(value, int) and not isinstance(value, bool) else None


@dataclass(frozen=True)
class SeedEvaluation:
    """
    One training seed's final evaluation.

    :param seed: the training seed
    :param values: ``MHR`` / ``MSR`` -> the value in %
    :param episodes: evaluation episodes (None if the result does not say)
    :param eval_seed: base seed of the evaluation's env copies (None if the result does not say)
    :param action: the deterministic action (``argmax``, ``softmax``; ``""`` if the result does not say)
    :param timesteps: agent-steps trained (None if the result does not say)
    """

    seed: int
    values: Mapping[str, float]
    episodes: int | None = None
    eval_seed: int | None = None
    action: str = ""
    timesteps: int | None = None

    @classmethod
    def from_result(cls, seed: int, result: Mapping[str, Any]) -> SeedEvaluation | None:
        """
        :param seed: the run's training seed
        :param result: its ``result.json``
        :return: its final evaluation, None when the result has no finite ``final_eval`` MHR and MSR
        """
        block = result.get("final_eval")
        if not isinstance(block, Mapping):
            return None
        values = {metric: _number(block.get(metric)) for metric in SPREAD_METRICS}
        if any(value is None for value in values.values()):
            return None
        action = block.get("deterministic_action")
        return cls(
            seed,
            {metric: float(value) * scale(metric) for metric, value in values.items() if value is not None},
            _integer(block.get("episodes")),
            _integer(block.get("seed")),
            action if isinstance(action, str) else "",
            _integer(result.get("timesteps")),
        )


@dataclass
class SeedSpread:
    """
    The seeds of one (row, scenario).

    :param name: our row
    :param scenario: the scenario
    :param asked: the training seeds of the grid
    :param evaluations: the seeds with a final evaluation, by seed
    :param unevaluated: seeds whose ``result.json`` has no final evaluation
    """

    name: str
    scenario: str
    asked: list[int] = field(default_factory=list)
    evaluations: list[SeedEvaluation] = field(default_factory=list)
    unevaluated: list[int] = field(default_factory=list)

    @property
    def without_result(self) -> list[int]:
        """Seeds of the grid with no ``result.json``."""
        have = {e.seed for e in self.evaluations} | set(self.unevaluated)
        return [seed for seed in self.asked if seed not in have]

    def values(self, metric: str) -> list[float]:
        """:return: one value per evaluated seed, in seed order"""
        return [e.values[metric] for e in self.evaluations]

    def mean(self, metric: str) -> float:
        """:return: the mean over seeds (nan without any)"""
        values = self.values(metric)
        return float(np.mean(values)) if values else math.nan

    def std(self, metric: str) -> float:
        """:return: the sample std over seeds (``ddof=1``; nan with fewer than 2)"""
        return sample_std(self.values(metric))

    def worst(self, metric: str) -> SeedEvaluation | None:
        """:return: the seed with the highest value (ties: the lowest seed), None without any"""
        return max(self.evaluations, key=lambda e: e.values[metric], default=None)

    def paper(self, metric: str) -> tuple[float, float] | None:
        """:return: the paper's (mean, std) this row is held against"""
        return paper_value(self.scenario, self.name, metric)

    def below_paper(self, metric: str) -> float:
        """:return: the share of seeds strictly below the paper's mean (nan without seeds or paper value)"""
        paper = self.paper(metric)
        return share_below(self.values(metric), paper[0]) if paper is not None else math.nan

    def below_paper_all(self) -> float:
        """:return: the share of seeds below the paper's mean in every metric (the seeds that beat the paper's row)"""
        beats = [beats_paper_row(self.scenario, self.name, e.values) for e in self.evaluations]
        if not beats or None in beats:
            return math.nan
        return float(np.mean([bool(b) for b in beats]))

    def counts(self, key: str) -> dict[str, list[int]]:
        """:return: each distinct evaluation setting (``episodes``, ``eval_seed``, ``action``) -> its seeds"""
        out: dict[str, list[int]] = {}
        for e in self.evaluations:
            value = getattr(e, key)
            out.setdefault("unknown" if value is None or value == "" else str(value), []).append(e.seed)
        return out


def collect_spreads(
    specs: Sequence[RunSpec], finished: Iterable[tuple[RunSpec, Mapping[str, Any]]]
) -> dict[tuple[str, str], SeedSpread]:
    """
    :param specs: the grid's runs
    :param finished: the finished runs and their ``result.json``
    :return: (scenario, row) -> the spread of its seeds, for every (row, scenario) of the grid
    """
    spreads: dict[tuple[str, str], SeedSpread] = {}
    for spec in specs:
        spread = spreads.setdefault((spec.scenario, spec.row.name), SeedSpread(spec.row.name, spec.scenario))
        spread.asked.append(spec.seed)
    for spec, result in sorted(finished, key=lambda item: item[0].seed):
        spread = spreads.setdefault((spec.scenario, spec.row.name), SeedSpread(spec.row.name, spec.scenario))
        evaluation = SeedEvaluation.from_result(spec.seed, result)
        if evaluation is None:
            spread.unevaluated.append(spec.seed)
        else:
            spread.evaluations.append(evaluation)
    return spreads
