"""
``results/osl_large_calibration.md`` and its plot, from the calibration record of
:mod:`sb3_marl.experiments.osl.calibration`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_marl.experiments.osl.calibration import (
    CANDIDATES,
    HEURISTICS,
    MARKDOWN_NAME,
    PLOT_NAME,
    SURGE_MIN_SR,
    SWEEP_MAX_SR,
    large_ids,
    registered_kwargs,
)
from sb3_marl.experiments.osl.sr_plot import plot_sr_vs_steps

LABELS = {"sweep": "sweep", "surge_cast": "surge-cast", "chemotaxis": "chemotaxis"}


def _sr(cell: Mapping[str, Any] | None, t: int) -> float | None:
    if not cell:
        return None
    value = cell["SR"].get(str(t))
    return None if value is None else float(value)


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f}"


def _passes(row: Mapping[str, Any], t: int) -> bool | None:
    """:return: whether sweep <= 50 % and surge-cast >= 80 % at ``t`` (None if a cell is missing)"""
    sweep, surge = _sr(row.get("sweep"), t), _sr(row.get("surge_cast"), t)
    if sweep is None or surge is None:
        return None
    return sweep <= SWEEP_MAX_SR and surge >= SURGE_MIN_SR


def _ordered(row_by_id: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """:return: the (env id, row) pairs in registration order (the JSON file sorts its keys)"""
    order = {env_id: k for k, env_id in enumerate(large_ids())}
    return sorted(row_by_id.items(), key=lambda item: order.get(item[0], len(order)))


def _margin(rows: Sequence[Mapping[str, Any]], t: int) -> tuple[float, float] | None:
    """:return: the smallest margins over ``rows`` at ``t``, (50 % - sweep SR, surge-cast SR - 80 %), if all ran"""
    sweeps = [_sr(r.get("sweep"), t) for r in rows]
    surges = [_sr(r.get("surge_cast"), t) for r in rows]
    if not rows or any(v is None for v in sweeps + surges):
        return None
    return SWEEP_MAX_SR - max(v for v in sweeps if v is not None), min(v for v in surges if v is not None) - SURGE_MIN_SR


def _screen(data: Mapping[str, Any]) -> list[str]:
    screen = data.get("screen", {})
    cells = screen.get("cells", {})
    if not cells:
        return []
    limits = [int(t) for t in screen["limits"]]
    lines = [
        f"## Screening: {screen['episodes']} episodes per cell, one run of {screen['max_steps']} decisions",
        "",
        "SR(T) in %: the share of the episodes found within T decisions. `ok` = sweep <= 50 % and surge-cast >= 80 %.",
        "",
        "| candidate | env id | "
        + " | ".join(f"sweep SR({t})" for t in limits)
        + " | "
        + " | ".join(f"surge-cast SR({t})" for t in limits)
        + " | "
        + " | ".join(f"bars at {t}" for t in limits)
        + " |",
        "|---|---|" + "---:|" * (3 * len(limits)),
    ]
    verdicts = []
    best: tuple[float, str, int] | None = None
    for candidate in CANDIDATES:
        rows = cells.get(candidate.name, {})
        for env_id, row in _ordered(rows):
            marks = ["—" if (ok := _passes(row, t)) is None else ("ok" if ok else "no") for t in limits]
            lines.append(
                f"| {candidate.name} | `{env_id}` | "
                + " | ".join(_pct(_sr(row.get("sweep"), t)) for t in limits)
                + " | "
                + " | ".join(_pct(_sr(row.get("surge_cast"), t)) for t in limits)
                + " | "
                + " | ".join(marks)
                + " |"
            )
        if rows:
            held = []
            for t in limits:
                margin = _margin(list(rows.values()), t)
                if margin is not None and min(margin) >= 0:
                    held.append(f"{t} (margins: sweep {100 * margin[0]:+.1f}, surge-cast {100 * margin[1]:+.1f})")
                    if len(rows) == len(large_ids()) and (best is None or min(margin) > best[0]):
                        best = (min(margin), candidate.name, t)
            verdicts.append(
                f"- **{candidate.name}** ({candidate.note}; {len(rows)} id(s)): bars hold on every id at T = "
                + (", ".join(held) if held else "none of the limits")
            )
    lines += ["", *verdicts, ""]
    if best is not None:
        lines += [
            f"Chosen: the candidate and step limit with the widest smaller margin over all six ids, **{best[1]} at "
            f"T = {best[2]}** ({100 * best[0]:+.1f} points on the tighter bar); the registered ids use it.",
            "",
        ]
    return lines


def _final(data: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    final = data.get("final", {})
    cells = final.get("cells", {}).get("registered", {})
    if not cells:
        return [], []
    lines = [
        f"## The registered ids: {final['episodes']} episodes per cell, every heuristic",
        "",
        "SR in % at the id's step limit T (`max_cycles`); ASS = mean decisions of the episodes found within T; margin = "
        "50 % - sweep SR and surge-cast SR - 80 % (percentage points).",
        "",
        "| env id | T | "
        + " | ".join(f"{LABELS[p]} SR" for p in HEURISTICS)
        + " | "
        + " | ".join(f"{LABELS[p]} ASS" for p in HEURISTICS)
        + " | sweep margin | surge-cast margin | bars |",
        "|---|---:|" + "---:|" * (2 * len(HEURISTICS) + 2) + "---|",
    ]
    failures = []
    for env_id, row in _ordered(cells):
        t = int(registered_kwargs(env_id).get("max_cycles", 300))
        sweep, surge = _sr(row.get("sweep"), t), _sr(row.get("surge_cast"), t)
        ok = _passes(row, t)
        if ok is False:
            failures.append(f"{env_id}: sweep {_pct(sweep)} %, surge-cast {_pct(surge)} % at T = {t}")
        margins = [
            "—" if sweep is None else f"{100 * (SWEEP_MAX_SR - sweep):+.1f}",
            "—" if surge is None else f"{100 * (surge - SURGE_MIN_SR):+.1f}",
        ]
        lines.append(
            f"| `{env_id}` | {t} | "
            + " | ".join(_pct(_sr(row.get(p), t)) for p in HEURISTICS)
            + " | "
            + " | ".join("—" if not row.get(p) or row[p]["ASS"] is None else f"{row[p]['ASS']:.1f}" for p in HEURISTICS)
            + f" | {margins[0]} | {margins[1]} | {'—' if ok is None else ('ok' if ok else 'MISSED')} |"
        )
    limits = [int(t) for t in final["limits"]]
    lines += [
        "",
        "SR at other step limits (%):",
        "",
        "| env id | " + " | ".join(f"{LABELS[p]} SR({t})" for p in HEURISTICS for t in limits) + " |",
        "|---|" + "---:|" * (len(HEURISTICS) * len(limits)),
    ]
    for env_id, row in _ordered(cells):
        lines.append(f"| `{env_id}` | " + " | ".join(_pct(_sr(row.get(p), t)) for p in HEURISTICS for t in limits) + " |")
    lines += ["", f"![success rate against the step limit]({PLOT_NAME})", ""]
    return lines, failures


def render_markdown(data: Mapping[str, Any]) -> tuple[str, list[str]]:
    """
    :param data: the calibration record
    :return: the markdown text and the final cells that miss a bar
    """
    final_lines, failures = _final(data)
    head = [
        "# Large odor rooms: calibration with the heuristics (issue 24)",
        "",
        "The `OdorSource-Large-*` ids are SPEC 2's task in a larger hall with the source anywhere in a large region "
        "(geometry, sources and defaults: the card of `envs/odor_source/odor_source.py`). They were calibrated with the "
        "scripted heuristics before any training, against two bars on every id: the blind `sweep` (a lawnmower over "
        f"the source region that never senses odor) finds the source in at most {100 * SWEEP_MAX_SR:.0f} % of the "
        f"episodes, `surge_cast` in at least {100 * SURGE_MIN_SR:.0f} %.",
        "",
        f"Seeding: {data.get('seeding', '')}, base seed {data.get('final', data.get('screen', {})).get('seed', '')}. "
        "A run keeps every episode's first-success step, so one run at the largest step limit gives SR(T) for every "
        "smaller T. Numbers: `osl_large_calibration.json`.",
        "",
        "Commands:",
        "",
        *[f"- {stage}: `{c}`" for stage in ("screen", "final") for c in data.get(stage, {}).get("commands", [])],
        "",
    ]
    return "\n".join(head + _screen(data) + final_lines), failures


def write_outputs(data: Mapping[str, Any], results: Path) -> list[str]:
    """
    Write the markdown table and the plot from the JSON record.

    :param data: the calibration record
    :param results: the results folder
    :return: the final cells that miss a bar (``env id: reason``)
    """
    text, failures = render_markdown(data)
    (results / MARKDOWN_NAME).write_text(text)
    final = data.get("final", {})
    cells = final.get("cells", {}).get("registered", {})
    curves = {
        env_id: {p: cells[env_id][p]["first_success"] for p in HEURISTICS if "first_success" in cells[env_id].get(p, {})}
        for env_id in large_ids()
        if env_id in cells
    }
    curves = {k: v for k, v in curves.items() if v}
    if curves:
        plot_sr_vs_steps(
            curves,
            results / PLOT_NAME,
            int(final["max_steps"]),
            {env_id: int(registered_kwargs(env_id).get("max_cycles", 300)) for env_id in curves},
            title=f"Heuristics on the large odor rooms: share of the {final['episodes']} fixed-seed episodes found "
            "within T decisions",
        )
    return failures
