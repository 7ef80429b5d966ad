"""
The large odor rooms' results (issue 24): ``osl_large.md``, the success rate against the step limit of every method
(``osl_large_sr_vs_steps_all.png``) and the training curves (``osl_large_curves.png``).

Every cell is evaluated on the same fixed episodes (:mod:`sb3_marl.experiments.osl.fixed_episodes`, the calibration's),
deterministically, at the id's step limit ``T``. A learned cell is the mean ± std over training seeds of the final
model's evaluation (``final_eval``, with each episode's first-success step); a heuristic cell is one evaluation. The
t-tests compare the per-seed values of two rows trained on the same id (two-tailed Student's t,
:func:`sb3_marl.experiments.core.stats.ttest`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import RunSpec
from sb3_marl.experiments.core.stats import ALPHA, ttest
from sb3_marl.experiments.osl.calibration import registered_kwargs
from sb3_marl.experiments.osl.fixed_episodes import SEEDING
from sb3_marl.experiments.osl.grid import HEURISTICS, LARGE_CONDITIONS, OSL_CONDITIONS, OSL_GRID
from sb3_marl.experiments.osl.heuristics import read_heuristic
from sb3_marl.experiments.osl.plot import plot_curves
from sb3_marl.experiments.osl.report import finite, format_seeds, methods_section
from sb3_marl.experiments.osl.sr_plot import plot_sr_vs_steps

REPORT_NAME = "osl_large.md"
#: The committed report's command (``--results`` added): the ablation's grid, aggregated from its kept records.
AGGREGATE_COMMAND = (
    "osl --aggregate-only --seeds 5 --algos ppo ppo_av ppo_w avwppo surge_cast chemotaxis sweep --conditions "
    + " ".join(LARGE_CONDITIONS)
)
CURVES_PREFIX = "osl_large"
SR_PLOT_NAME = "osl_large_sr_vs_steps_all.png"
#: Table metrics: key of the evaluation summary -> column title.
COLUMNS: dict[str, str] = {"SR": "SR", "ASS": "ASS", "ASS_all": "ASS_all", "efficiency": "η", "collisions": "coll."}
#: The t-tests: (row, the row it is tested against); Δ = the first minus the second.
PAIRS: tuple[tuple[str, str], ...] = (
    ("ppo_av", "ppo"),
    ("ppo_w", "ppo"),
    ("avwppo", "ppo"),
    ("avwppo", "ppo_av"),
    ("avwppo", "ppo_w"),
)
TESTED: tuple[tuple[str, float], ...] = (("SR", 100.0), ("ASS", 1.0), ("ASS_all", 1.0))
#: The quality bars of issue 24 for AVW-PPO on every large id.
BAR_SR = 0.95
BAR_TRAIN_S = 20 * 60.0


def step_limit(condition: str) -> int:
    """:return: the step limit ``T`` of a condition's id"""
    return int(registered_kwargs(OSL_CONDITIONS[condition]).get("max_cycles", 300))


def collect(results: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], dict[str, list[Any]]]:
    """:return: (condition, method) -> metric -> one value per training seed (``first_success``: one list per seed)"""
    cells: dict[tuple[str, str], dict[str, list[Any]]] = {}
    for result in results:
        cell = cells.setdefault((str(result["scenario"]), str(result["paper_name"])), {})
        final = result.get("final_eval") or {}
        for key in COLUMNS:
            cell.setdefault(key, []).append(finite(final.get(key)))
        cell.setdefault("episodes", []).append(final.get("episodes"))
        if "first_success" in final:
            cell.setdefault("first_success", []).append(list(final["first_success"]))
        cell.setdefault("train_min", []).append(finite(result.get("train_wall_time_s")) / 60.0)
        cell.setdefault("timesteps", []).append(finite(result.get("timesteps")))
    return cells


def _p_text(p: float) -> str:
    return "n/a" if math.isnan(p) else f"{p:.3g}{'*' if p < ALPHA else ''}"


def _finite(values: Sequence[float]) -> list[float]:
    return [v for v in values if not math.isnan(v)]


def _table(
    condition: str,
    cells: Mapping[tuple[str, str], Mapping[str, list[Any]]],
    learned: Sequence[str],
    results_dir: Path,
    heuristics: Sequence[str],
) -> list[str]:
    lines = [
        f"## {condition} (`{OSL_CONDITIONS[condition]}`, T = {step_limit(condition)})",
        "",
        "| method | seeds | agent-steps trained | train time (min) | episodes | " + " | ".join(COLUMNS.values()) + " |",
        "|---|---|---|---|---|" + "---|" * len(COLUMNS),
    ]
    for name in learned:
        cell = cells.get((condition, name))
        if cell is None:
            continue
        steps = sorted({int(v) for v in _finite(cell["timesteps"])})
        episodes = sorted({int(n) for n in cell["episodes"] if isinstance(n, int)})
        cols = [format_seeds(cell[m], m) for m in COLUMNS]
        lines.append(
            f"| {OSL_GRID[name].label} | {len(cell['SR'])} | {', '.join(map(str, steps))} | "
            f"{format_seeds(cell['train_min'], 'train_min')} | {', '.join(map(str, episodes))} | " + " | ".join(cols) + " |"
        )
    for name in heuristics:
        data = read_heuristic(results_dir, name, condition)
        if data is None:
            continue
        cols = [format_seeds([finite(data.get(m))], m) for m in COLUMNS]
        lines.append(f"| {HEURISTICS[name]} | - | - | - | {data.get('episodes')} | " + " | ".join(cols) + " |")
    return [*lines, ""]


def _ttests(cells: Mapping[tuple[str, str], Mapping[str, list[Any]]], conditions: Sequence[str]) -> list[str]:
    rows = []
    for condition in conditions:
        for first, second in PAIRS:
            a, b = cells.get((condition, first)), cells.get((condition, second))
            if a is None or b is None:
                continue
            parts = []
            for metric, scale in TESTED:
                x, y = _finite(a[metric]), _finite(b[metric])
                delta = (np.mean(x) - np.mean(y)) * scale if x and y else math.nan
                parts += ["n/a" if math.isnan(delta) else f"{delta:+.3g}", _p_text(ttest(x, y)[1])]
            rows.append(f"| {condition} | {OSL_GRID[first].label} | {OSL_GRID[second].label} | " + " | ".join(parts) + " |")
    if not rows:
        return []
    return [
        "## t-tests against PPO, and AVW-PPO against each single component",
        "",
        "Two-tailed two-sample Student's t-test of the per-seed values (`scipy.stats.ttest_ind`); Δ = the row minus the "
        f"one it is tested against (negative Δ ASS = fewer steps to the source); `*` = p < {ALPHA}; n/a with fewer "
        "than 2 seeds on a side.",
        "",
        "| condition | row | vs | Δ SR (pp) | p SR | Δ ASS | p ASS | Δ ASS_all | p ASS_all |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def _mark(ok: bool | None) -> str:
    return "—" if ok is None else ("ok" if ok else "**no**")


def _bars(cells: Mapping[tuple[str, str], Mapping[str, list[Any]]], conditions: Sequence[str], results_dir: Path) -> list[str]:
    rows, held = [], 0
    for condition in conditions:
        cell = cells.get((condition, "avwppo"))
        if cell is None:
            continue
        sr, ass, minutes = _finite(cell["SR"]), _finite(cell["ASS"]), _finite(cell["train_min"])
        surge = read_heuristic(results_dir, "surge_cast", condition) or {}
        surge_ass = finite(surge.get("ASS"))
        ok_sr = float(np.mean(sr)) >= BAR_SR if sr else None
        ok_ass = float(np.mean(ass)) < surge_ass if ass and not math.isnan(surge_ass) else None
        ok_time = max(minutes) * 60.0 <= BAR_TRAIN_S if minutes else None
        held += bool(ok_sr and ok_ass and ok_time)
        rows.append(
            f"| {condition} | {format_seeds(cell['SR'], 'SR')} | {100 * min(sr):.1f}% | {format_seeds(cell['ASS'], 'ASS')} | "
            f"{'n/a' if math.isnan(surge_ass) else f'{surge_ass:.1f}'} | {max(minutes):.1f} | "
            f"{_mark(ok_sr)} | {_mark(ok_ass)} | {_mark(ok_time)} |"
            if sr and minutes
            else f"| {condition} | n/a | n/a | n/a | n/a | n/a | — | — | — |"
        )
    if not rows:
        return []
    return [
        "## Quality bars (issue 24)",
        "",
        f"AVW-PPO on every large id: SR >= {100 * BAR_SR:.0f} % (mean over seeds), ASS below surge-cast's, within "
        f"{BAR_TRAIN_S / 60:.0f} minutes of training per run (the longest run's training wall time).",
        "",
        "| condition | AVW-PPO SR | worst seed | AVW-PPO ASS | surge-cast ASS | longest training (min) | "
        f"SR >= {100 * BAR_SR:.0f} % | ASS < surge-cast | <= {BAR_TRAIN_S / 60:.0f} min |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"All three bars hold on {held} of {len(rows)} id(s) with an AVW-PPO run.",
        "",
    ]


def render_markdown(
    results: Sequence[Mapping[str, Any]], results_dir: Path, conditions: Sequence[str], names: Sequence[str], pending: int = 0
) -> str:
    """
    :param results: ``result.json`` contents of the learned runs on the large conditions
    :param results_dir: the results folder (heuristic evaluations)
    :param conditions: the large conditions, in table order
    :param names: methods requested (learned and heuristic)
    :param pending: runs of the grid without a result yet
    :return: the markdown text
    """
    cells = collect(results)
    learned = [n for n in OSL_GRID if n in names]
    heuristics = [n for n in HEURISTICS if n in names]
    lines = [
        "# Odor source localization in the large hall (issue 24)",
        "",
        f"Deterministic evaluation on the same fixed episodes for every method ({SEEDING}, base seed 10000: the "
        "calibration's episodes, `osl_large_calibration.md`), at the id's step limit T. Learned methods: mean ± std over "
        "training seeds (sample std; none with one seed). SR in %; ASS = mean steps of the episodes found; ASS_all = "
        "failures counted as T; η = mean LB/steps of the episodes found; coll. = cancelled moves per episode; "
        "n/a = not recorded (a heuristic cell taken from the calibration record has no η or collisions).",
        "",
    ]
    for condition in conditions:
        lines += _table(condition, cells, learned, results_dir, heuristics)
    lines += _ttests(cells, conditions)
    lines += _bars(cells, conditions, results_dir)
    figures = []
    if any("first_success" in cell for cell in cells.values()) or heuristics:
        figures.append(f"![success rate against the step limit, every method]({SR_PLOT_NAME})")
    if results:
        figures.append(f"![training curves]({CURVES_PREFIX}_curves.png)")
    if figures:
        lines += ["## Figures", "", *(f"{f}\n" for f in figures)]
    lines += methods_section(learned, heuristics, pending)
    return "\n".join(lines) + "\n"


def plot_sr(
    results: Sequence[Mapping[str, Any]], results_dir: Path, conditions: Sequence[str], names: Sequence[str]
) -> list[Path]:
    """:return: ``osl_large_sr_vs_steps_all.png`` (none without first-success steps)"""
    cells = collect(results)
    learned: dict[str, dict[str, list[list[int]]]] = {}
    curves: dict[str, dict[str, list[int]]] = {}
    for condition in conditions:
        env_id = OSL_CONDITIONS[condition]
        for name in OSL_GRID:
            seeds = cells.get((condition, name), {}).get("first_success")
            if name in names and seeds:
                learned.setdefault(env_id, {})[name] = seeds
        for name in HEURISTICS:
            data = read_heuristic(results_dir, name, condition) if name in names else None
            if data and "first_success" in data:
                curves.setdefault(env_id, {})[name] = data["first_success"]
    ids = [OSL_CONDITIONS[c] for c in conditions if OSL_CONDITIONS[c] in learned or OSL_CONDITIONS[c] in curves]
    if not ids:
        return []
    limits = {OSL_CONDITIONS[c]: step_limit(c) for c in conditions}
    path = plot_sr_vs_steps(
        {env_id: curves.get(env_id, {}) for env_id in ids},
        results_dir / SR_PLOT_NAME,
        max(limits[env_id] for env_id in ids),
        {env_id: limits[env_id] for env_id in ids},
        title="Large odor rooms: share of the fixed episodes found within T decisions (learned: mean ± std over seeds)",
        learned=learned,
    )
    return [path]


def write_large(
    results_dir: Path,
    runs: Sequence[tuple[RunSpec, Path]],
    results: Sequence[Mapping[str, Any]],
    conditions: Sequence[str],
    names: Sequence[str],
    pending: int = 0,
) -> list[Path]:
    """:return: the files written: ``osl_large.md``, the SR-vs-step-limit plot and the training curves"""
    path = results_dir / REPORT_NAME
    path.write_text(render_markdown(results, results_dir, conditions, names, pending))
    written = [path, *plot_sr(results, results_dir, conditions, names)]
    return written + plot_curves(runs, conditions, results_dir, CURVES_PREFIX, blocks=True)
