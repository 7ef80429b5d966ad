"""
The warehouse's quality bars (issue 19), each a yes / no with the figures it compares: the best learned method of a
scenario against the straight-line controller and the planner, and the paper's algorithm (MADDPG) on its own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from sb3_marl.experiments.warehouse.grid import (
    BAR_EPISODE,
    BEST_ARRIVAL,
    CONVERGED_TOLERANCE,
    PAPER_ARRIVAL,
    PAPER_EPISODES,
)

#: The reference controllers the bars compare with (``references.REFERENCE_POLICIES``).
STRAIGHT_LINE, PLANNER = "straight_line", "planner"


@dataclass(frozen=True)
class Check:
    """
    One bar: whether it is met (None: its figures are missing) and the figures, as the report prints them.

    :param title: what is compared, as a column title
    :param passed: met or not (None: not measurable)
    :param detail: the figures, e.g. ``7.77 < 7.91, 10.43``
    """

    title: str
    passed: bool | None
    detail: str

    @property
    def cell(self) -> str:
        """:return: ``yes (figures)``, ``no (figures)`` or ``n/a``"""
        if self.passed is None:
            return "n/a"
        return f"{'yes' if self.passed else 'no'} ({self.detail})"


def _finite(*values: float | None) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _at_most(title: str, value: float | None, bound: float | None, percent: bool = False, strict: bool = False) -> Check:
    """:return: ``value <= bound`` (``<`` if ``strict``), printed as figures"""
    if not _finite(value, bound):
        return Check(title, None, "")
    assert value is not None and bound is not None
    scale, unit = (100.0, "%") if percent else (1.0, "")
    passed = value < bound if strict else value <= bound
    sign = ("<" if passed else ">=") if strict else ("<=" if passed else ">")
    return Check(title, passed, f"{value * scale:.2f}{unit} {sign} {bound * scale:.2f}{unit}")


def _at_least(title: str, value: float | None, bound: float) -> Check:
    """:return: the rate ``value >= bound``"""
    if not _finite(value):
        return Check(title, None, "")
    assert value is not None
    return Check(title, value >= bound, f"{100 * value:.1f}% {'>=' if value >= bound else '<'} {100 * bound:.0f}%")


def best_checks(final: Mapping[str, float], references: Mapping[str, Mapping[str, float]]) -> list[Check]:
    """
    :param final: the method's mean over seeds of its final evaluation's metrics
    :param references: reference policy -> its evaluation on the same episodes
    :return: D_ep below both references', arrival at T, and both contact counts at most the straight-line's
    """
    line, planner = references.get(STRAIGHT_LINE, {}), references.get(PLANNER, {})
    d_ep, bound = final.get("D_ep"), min(line.get("D_ep", math.nan), planner.get("D_ep", math.nan))
    return [
        _at_most("D_ep < straight line, planner", d_ep, bound, strict=True),
        _at_least(f"arrival at T >= {100 * BEST_ARRIVAL:.0f}%", final.get("arrival_rate"), BEST_ARRIVAL),
        _at_most("AGV-shelf <= straight line", final.get("collisions_shelf"), line.get("collisions_shelf")),
        _at_most("AGV-AGV <= straight line", final.get("collisions_agv"), line.get("collisions_agv")),
    ]


def paper_checks(
    final: Mapping[str, float],
    at_bar: float | None,
    at_end: float | None,
    references: Mapping[str, Mapping[str, float]],
) -> list[Check]:
    """
    :param final: the MADDPG row's mean over seeds of its final evaluation's metrics
    :param at_bar: its mean training D_ep over the window ending at episode :data:`BAR_EPISODE`
    :param at_end: the same at episode :data:`PAPER_EPISODES`
    :param references: reference policy -> its evaluation on the same episodes
    :return: converged by episode 3000, arrival at T, D_ep at most the straight-line controller's
    """
    if _finite(at_bar, at_end) and at_end:
        assert at_bar is not None and at_end is not None
        gap = abs(at_bar - at_end) / at_end
        converged = Check(
            f"converged by {BAR_EPISODE}", gap <= CONVERGED_TOLERANCE, f"{at_bar:.2f} vs {at_end:.2f} at {PAPER_EPISODES}"
        )
    else:
        converged = Check(f"converged by {BAR_EPISODE}", None, "")
    return [
        converged,
        _at_least(f"arrival at T >= {100 * PAPER_ARRIVAL:.0f}%", final.get("arrival_rate"), PAPER_ARRIVAL),
        _at_most("D_ep <= straight line", final.get("D_ep"), references.get(STRAIGHT_LINE, {}).get("D_ep")),
    ]


def verdict(checks: list[Check]) -> str:
    """:return: ``yes`` if every check is met, ``no`` if one is not, ``n/a`` if one cannot be measured"""
    if any(c.passed is False for c in checks):
        return "no"
    return "n/a" if any(c.passed is None for c in checks) else "yes"
