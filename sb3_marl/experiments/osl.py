"""
The odor-source-localization results (seed 001): heuristic evaluations, ``osl.md`` (three turbulence levels),
``osl_obstacles.md`` (the paper's Tab. 4: the obstacle room at three wind speeds) and training curves.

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

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.grid import EVAL_SEED
from sb3_marl.experiments.metrics import mean_curve, moving_average, read_episode_metrics
from sb3_marl.experiments.osl_grid import (
    CURVE_WINDOW,
    HEURISTICS,
    OBSTACLE_CONDITIONS,
    OSL_CONDITIONS,
    OSL_GRID,
    TURBULENCE_CONDITIONS,
    OslRunSpec,
)
from sb3_marl.experiments.run_one import EPISODES_FILE, EVAL_COPIES, write_json
from sb3_marl.experiments.table2 import ttest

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
    sr = _num(block.get("success"))
    ass_all = _num(block.get("steps"))
    ass = (ass_all - (1.0 - sr) * t_max) / sr if sr > 0 else math.nan
    return {
        "SR": sr,
        "ASS": ass,
        "ASS_all": ass_all,
        "efficiency": _num(block.get("efficiency")),
        "collisions": _num(block.get("collisions")),
    }


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else math.nan


# ------------------------------------------------------------------------------------------ heuristics
def heuristic_path(results: Path, policy: str, condition: str) -> Path:
    """:return: ``<results>/osl/heuristics/<policy>_<condition>.json``"""
    return Path(results) / "osl" / "heuristics" / f"{policy}_{condition}.json"


def evaluate_heuristic(policy: str, condition: str, n_episodes: int = 1000, seed: int = EVAL_SEED) -> dict[str, Any]:
    """
    Deterministic evaluation of a heuristic on the same fixed seeds as the learned models.

    :param policy: ``random`` or a reference policy of the odor env (``surge_cast``, ``chemotaxis``, ``sweep``)
    :param condition: a key of :data:`OSL_CONDITIONS`
    :param n_episodes: episodes
    :param seed: base seed (copy k seeded ``seed + k``; the random walk's action space seeded ``seed``)
    :return: the env's summary (SR, ASS, ASS_all, efficiency, collisions, episodes) with the seeding and wall time
    """
    import time

    from envs.odor_source import summarize
    from sb3_marl.evaluation import evaluate_episodes, random_policy, reference_policy
    from sb3_marl.vec_env import make_vec_env

    start = time.time()
    copies = max(1, min(EVAL_COPIES, n_episodes))
    env = make_vec_env(OSL_CONDITIONS[condition], n_envs=copies, seed=seed)
    try:
        if policy == "random":
            env.action_space.seed(seed)
            act = random_policy(env)
        else:
            act = reference_policy(env, policy)
        result = evaluate_episodes(act, env, n_eval_episodes=n_episodes, deterministic=True, seed=seed)
    finally:
        env.close()
    summary = summarize(result.metrics)
    summary.update(
        policy=policy,
        condition=condition,
        env_id=OSL_CONDITIONS[condition],
        seed=seed,
        seeding=f"{copies} env copies, copy k seeded {seed} + k",
        wall_time_s=round(time.time() - start, 3),
    )
    return summary


def run_heuristics(
    results: Path, policies: Sequence[str], conditions: Sequence[str], n_episodes: int = 1000, echo: Any = print
) -> None:
    """
    Evaluate every (heuristic, condition) without a stored result (``heuristic_path``), writing it atomically.

    :param results: the results folder
    :param policies: heuristic names
    :param conditions: conditions
    :param n_episodes: episodes per cell
    :param echo: where progress lines go
    """
    todo = [(p, c) for p in policies for c in conditions if not heuristic_path(results, p, c).is_file()]
    echo(f"{len(policies) * len(conditions)} heuristic cells: {len(todo)} to evaluate")
    for k, (policy, condition) in enumerate(todo, 1):
        path = heuristic_path(results, policy, condition)
        path.parent.mkdir(parents=True, exist_ok=True)
        summary = evaluate_heuristic(policy, condition, n_episodes)
        write_json(path, summary)
        echo(
            f"[{k}/{len(todo)}] {policy} on {condition}: SR {100 * summary['SR']:.1f}%, ASS {summary['ASS']:.1f}, "
            f"ASS_all {summary['ASS_all']:.1f} ({summary['wall_time_s']:.0f} s)"
        )


def read_heuristic(results: Path, policy: str, condition: str) -> dict[str, Any] | None:
    """:return: a stored heuristic evaluation, or None"""
    try:
        data = json.loads(heuristic_path(results, policy, condition).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# --------------------------------------------------------------------------------------------- tables
def collect(results: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], dict[str, list[float]]]:
    """:return: (condition, method) -> metric -> one value per training seed"""
    cells: dict[tuple[str, str], dict[str, list[float]]] = {}
    for result in results:
        cell = cells.setdefault((str(result["scenario"]), str(result["paper_name"])), {})
        for key, value in from_final_eval(result.get("final_eval") or {}).items():
            cell.setdefault(key, []).append(value)
        cell.setdefault("train_s", []).append(_num(result.get("train_wall_time_s")))
        cell.setdefault("timesteps", []).append(_num(result.get("timesteps")))
    return cells


def _fmt(values: Sequence[float], metric: str) -> str:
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
            cols = [_fmt(cell[m], m) for m in COLUMNS]
            lines.append(
                f"| {OSL_GRID[name].label} | {len(cell['SR'])} | {', '.join(map(str, steps))} | "
                f"{_fmt(cell['train_s'], 'train_s')} | " + " | ".join(cols) + " |"
            )
        for name in heuristics:
            data = read_heuristic(results_dir, name, condition)
            if data is None:
                continue
            cols = [_fmt([_num(data.get(m))], m) for m in COLUMNS]
            lines.append(f"| {HEURISTICS[name]} | - | - | - | " + " | ".join(cols) + " |")
        lines.append("")
    lines += _ttests(cells, conditions, learned)
    lines += ["## Methods", ""]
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
    return "\n".join(lines) + "\n"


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


# --------------------------------------------------------------------------------------------- curves
def plot_curves(
    runs: Sequence[tuple[OslRunSpec, Path]], conditions: Sequence[str], out: Path, prefix: str = "osl"
) -> list[Path]:
    """
    ``<prefix>_curves.png``: success rate and episode length of the training episodes (moving average over
    :data:`CURVE_WINDOW` episodes, mean over seeds) against agent-steps; one column per condition, one line per method
    (the paper's "iterative process for each algorithm").

    :param runs: finished learned runs and their folders
    :param conditions: columns
    :param out: the PNG path's folder
    :param prefix: file name prefix
    :return: the PNG paths (none without data)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = [(spec, read_episode_metrics(d / EPISODES_FILE)) for spec, d in runs if (d / EPISODES_FILE).is_file()]
    frames = [(spec, frame) for spec, frame in frames if spec.scenario in conditions]
    if not frames:
        return []
    shown = [c for c in conditions if any(spec.scenario == c for spec, _ in frames)]
    metrics = (("success", "success rate (%)", 100.0), ("steps", "search steps", 1.0))
    fig, axes = plt.subplots(len(metrics), len(shown), figsize=(4.5 * len(shown), 3.2 * len(metrics)), squeeze=False)
    for j, condition in enumerate(shown):
        for i, (metric, label, scale) in enumerate(metrics):
            ax = axes[i][j]
            for name, row in OSL_GRID.items():
                curves = [
                    moving_average(frame, metric, CURVE_WINDOW)
                    for spec, frame in frames
                    if spec.scenario == condition and spec.row.name == name and metric in frame
                ]
                x, y = mean_curve(curves)
                if len(x):
                    ax.plot(x, y * scale, label=f"{row.label} ({len(curves)} seed(s))")
            ax.set_title(condition)
            ax.set_xlabel("agent-steps")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
    fig.suptitle(f"training episodes, moving average over {CURVE_WINDOW}, mean over seeds", fontsize=10)
    fig.tight_layout()
    path = Path(out) / f"{prefix}_curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [path]


def write_outputs(
    results_dir: Path,
    runs: Sequence[tuple[OslRunSpec, Path]],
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
