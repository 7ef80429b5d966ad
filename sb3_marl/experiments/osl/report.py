"""
The odor-source-localization results (seed 001): ``osl.md`` (three turbulence levels), ``osl_obstacles.md`` (the
paper's Tab. 4: the obstacle room at three wind speeds) and their training curves.

Every cell is the deterministic evaluation of 1000 episodes on fixed seeds (50 env copies, copy k seeded 10000 + k:
the same first episode of each copy for every method; later episodes depend on how long the earlier ones took).
A learned cell is the mean ± std over its training seeds of the final model's
evaluation (``run_one``'s ``final_eval``); a heuristic cell is one evaluation (no training seed).

Metrics (SPEC 2.6): SR; ASS, the mean steps of the successful episodes; ASS_all, failures counted as T_max = 300;
η, the mean LB / steps of the successes; collisions per episode. A run's ``final_eval`` holds the means over all
episodes of ``success`` and ``steps``; an episode fails only by running out the 300 steps, so ASS_all is the mean of
``steps`` and ASS = (ASS_all - (1 - SR) 300) / SR.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import RunSpec
from sb3_marl.experiments.core.stats import ttest
from sb3_marl.experiments.osl.grid import HEURISTICS, OBSTACLE_CONDITIONS, OSL_CONDITIONS, OSL_GRID, TURBULENCE_CONDITIONS
from sb3_marl.experiments.osl.heuristics import read_heuristic
from sb3_marl.experiments.osl.plot import plot_curves

#: Episode limit of the odor env (SPEC 2.3).
T_MAX = 300
#: Table metrics: key -> column title.
COLUMNS: dict[str, str] = {"SR": "SR", "ASS": "ASS", "ASS_all": "ASS_all", "efficiency": "η", "collisions": "coll."}
#: The ablation t-tests: (full method, the row it is tested against), on the standard task and its harder variants.
ABLATION_PAIRS: tuple[tuple[str, str], ...] = (
    ("avwppo", "ppo"),
    ("avwppo", "ppo_av"),
    ("avwppo", "ppo_w"),
    ("avwppo_ego", "ppo_ego"),
    ("avwppo_odor", "ppo_odor"),
)


def from_final_eval(block: Mapping[str, Any], t_max: int = T_MAX) -> dict[str, float]:
    """
    :param block: a run's ``final_eval`` (means of ``success``, ``steps``, ``efficiency``, ``collisions``)
    :param t_max: the episode limit
    :return: SR, ASS, ASS_all, efficiency, collisions (see the module docstring for ASS)
    """
    sr = finite(block.get("success"))
    ass_all = finite(block.get("steps"))
    ass = (ass_all - (1.0 - sr) * t_max) / sr if sr > 0 else math.nan
    return {
        "SR": sr,
        "ASS": ass,
        "ASS_all": ass_all,
        "efficiency": finite(block.get("efficiency")),
        "collisions": finite(block.get("collisions")),
    }


def finite(value: Any) -> float:
    """:return: ``value`` as a float, nan unless it is a finite number"""
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else math.nan


def collect(results: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], dict[str, list[float]]]:
    """:return: (condition, method) -> metric -> one value per training seed"""
    cells: dict[tuple[str, str], dict[str, list[float]]] = {}
    for result in results:
        cell = cells.setdefault((str(result["scenario"]), str(result["paper_name"])), {})
        for key, value in from_final_eval(result.get("final_eval") or {}).items():
            cell.setdefault(key, []).append(value)
        cell.setdefault("train_s", []).append(finite(result.get("train_wall_time_s")))
        cell.setdefault("timesteps", []).append(finite(result.get("timesteps")))
    return cells


def format_seeds(values: Sequence[float], metric: str) -> str:
    """:return: the mean ± sample std of the finite values (SR in %), the mean alone for one, ``n/a`` for none"""
    data = [v for v in values if not math.isnan(v)]
    if not data:
        return "n/a"
    scale, unit, digits = (100.0, "%", 1) if metric == "SR" else (1.0, "", 3 if metric == "efficiency" else 1)
    mean = float(np.mean(data)) * scale
    if len(data) < 2:
        return f"{mean:.{digits}f}{unit}"
    return f"{mean:.{digits}f} ± {float(np.std(data, ddof=1)) * scale:.{digits}f}{unit}"


def render_table(
    title: str,
    results: Sequence[Mapping[str, Any]],
    results_dir: Path,
    conditions: Sequence[str],
    names: Sequence[str],
    pending: int = 0,
) -> str:
    """
    :param title: the heading
    :param results: ``result.json`` contents of the learned runs
    :param results_dir: the results folder (heuristic evaluations)
    :param conditions: table conditions (column groups)
    :param names: methods requested (learned and heuristic)
    :param pending: runs of the grid without a result yet
    :return: the markdown text
    """
    cells = collect(results)
    learned = [n for n in OSL_GRID if n in names]
    heuristics = [n for n in HEURISTICS if n in names]
    lines = [
        f"# {title}",
        "",
        "Deterministic evaluation, 1000 episodes per cell on fixed seeds (copy k seeded 10000 + k: every method starts "
        "from the same first episode in each copy; later episodes differ with the earlier ones' lengths). "
        "Learned methods: mean ± std over training seeds (sample std; none with one seed). "
        "SR in %; ASS = mean steps of successes; ASS_all = failures counted as 300; η = mean LB/steps of successes; "
        "coll. = cancelled moves per episode.",
        "",
    ]
    for condition in conditions:
        env_id = OSL_CONDITIONS[condition]
        lines += [
            f"## {condition} (`{env_id}`)",
            "",
            "| method | seeds | steps trained | train time (s) | " + " | ".join(COLUMNS.values()) + " |",
            "|---|---|---|---|" + "---|" * len(COLUMNS),
        ]
        for name in learned:
            cell = cells.get((condition, name))
            if cell is None:
                continue
            steps = sorted({int(v) for v in cell["timesteps"] if not math.isnan(v)})
            cols = [format_seeds(cell[m], m) for m in COLUMNS]
            lines.append(
                f"| {OSL_GRID[name].label} | {len(cell['SR'])} | {', '.join(map(str, steps))} | "
                f"{format_seeds(cell['train_s'], 'train_s')} | " + " | ".join(cols) + " |"
            )
        for name in heuristics:
            data = read_heuristic(results_dir, name, condition)
            if data is None:
                continue
            cols = [format_seeds([finite(data.get(m))], m) for m in COLUMNS]
            lines.append(f"| {HEURISTICS[name]} | - | - | - | " + " | ".join(cols) + " |")
        lines.append("")
    lines += _ttests(cells, conditions, learned)
    lines += methods_section(learned, heuristics, pending)
    return "\n".join(lines) + "\n"


def methods_section(learned: Sequence[str], heuristics: Sequence[str], pending: int = 0) -> list[str]:
    """:return: the ``## Methods`` lines: each row's settings, each heuristic, the runs without a result"""
    lines = ["## Methods", ""]
    for name in learned:
        row = OSL_GRID[name]
        lines.append(f"- {row.label} = `--algo {row.algo}` {dict(row.hyperparams)} env {dict(row.env_kwargs)}: {row.note}.")
    for name in heuristics:
        lines.append(
            f"- {HEURISTICS[name]} = the env's `{name}` policy (SPEC 2.4)."
            if name != "random"
            else "- random walk = a uniformly random heading every step."
        )
    if pending:
        lines.append(f"- {pending} run(s) of the grid have no result yet (failed or not run).")
    return lines


def _ttests(
    cells: Mapping[tuple[str, str], dict[str, list[float]]], conditions: Sequence[str], learned: Sequence[str]
) -> list[str]:
    """
    The ablation's two-tailed t-tests (``scipy.stats.ttest_ind``): each AVW-PPO row against the PPO variants of
    :data:`ABLATION_PAIRS` trained on the same task; Δ = AVW-PPO minus the variant.
    """
    pairs = [(ref, other) for ref, other in ABLATION_PAIRS if ref in learned and other in learned]
    if not pairs:
        return []
    lines = [
        "## Ablation t-tests (AVW-PPO vs each variant, over training seeds)",
        "",
        "Two-tailed two-sample t-test of the per-seed values; Δ = AVW-PPO minus the variant (negative Δ ASS_all = "
        "AVW-PPO searches faster); `*` = p < 0.05; n/a with fewer than 2 seeds on a side.",
        "",
        "| condition | AVW-PPO row | vs | Δ SR (pp) | p SR | Δ ASS_all | p ASS_all | Δ η | p η |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for condition in conditions:
        for reference, other in pairs:
            ref = cells.get((condition, reference))
            cell = cells.get((condition, other))
            if ref is None or cell is None:
                continue
            parts = []
            for metric, scale in (("SR", 100.0), ("ASS_all", 1.0), ("efficiency", 1.0)):
                delta = (np.nanmean(ref[metric]) - np.nanmean(cell[metric])) * scale
                _, p = ttest(ref[metric], cell[metric])
                p_text = "n/a" if math.isnan(p) else f"{p:.3g}{'*' if p < 0.05 else ''}"
                parts += [f"{delta:+.3g}", p_text]
            lines.append(
                f"| {condition} | {OSL_GRID[reference].label} | {OSL_GRID[other].label} | " + " | ".join(parts) + " |"
            )
    return [*lines, ""]


def write_outputs(
    results_dir: Path,
    runs: Sequence[tuple[RunSpec, Path]],
    results: Sequence[Mapping[str, Any]],
    conditions: Sequence[str],
    names: Sequence[str],
    pending: int = 0,
) -> list[Path]:
    """
    :return: the files written: ``osl.md`` (turbulence conditions), ``osl_obstacles.md`` (obstacle conditions),
        and their curves, each only when one of its conditions was requested
    """
    written: list[Path] = []
    groups = (
        ("osl", "Odor source localization: three turbulence levels (no obstacles, U = 0.5 m/s)", TURBULENCE_CONDITIONS),
        (
            "osl_obstacles",
            "Search performance in the obstacle room at different wind speeds (Tab. 4; medium turbulence)",
            OBSTACLE_CONDITIONS,
        ),
    )
    results_dir.mkdir(parents=True, exist_ok=True)
    for prefix, title, group in groups:
        chosen = [c for c in group if c in conditions]
        if not chosen:
            continue
        group_results = [r for r in results if r.get("scenario") in chosen]
        path = results_dir / f"{prefix}.md"
        path.write_text(render_table(title, group_results, results_dir, chosen, names, pending))
        written.append(path)
        written += plot_curves(runs, chosen, results_dir, prefix)
    return written
