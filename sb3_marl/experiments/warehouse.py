"""
Aggregate the warehouse grid (seed 000): ``warehouse.md`` (final metrics beside the reference policies and the
straight-line lower bound) and the paper's Figs. 7-14 (reward and average distance vs episode, mean ± std over seeds).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_marl.experiments.grid import EVAL_SEED
from sb3_marl.experiments.metrics import read_episode_metrics
from sb3_marl.experiments.run_one import EPISODES_FILE, EVAL_COPIES
from sb3_marl.experiments.warehouse_grid import (
    BAR_EPISODE,
    CURVE_WINDOW,
    WAREHOUSE_GRID,
    WAREHOUSE_METRICS,
    WarehouseRunSpec,
    warehouse_env_id,
)

#: The reference policies of the env, evaluated on the same seeds as the trained models.
REFERENCE_POLICIES: tuple[str, ...] = ("random", "straight_line", "planner")

#: The quality bar (issue 7): mean D_ep at most this, and arrival at T at least :data:`BAR_ARRIVAL`, by episode 3000.
BAR_D_EP = 5.0
BAR_ARRIVAL = 0.9

#: The row of :func:`d_ep_lower_bound` among the references.
LOWER_BOUND = "lower_bound"

#: Cache of the reference evaluations, inside the results folder.
REFERENCE_FILE = Path("warehouse") / "reference.json"

#: The curves: metric -> (file suffix, y label, the paper's figures).
CURVES: dict[str, tuple[str, str, str]] = {
    "reward_per_agent": ("reward", "episode reward per agent", "Figs. 7-10, Reward vs Episode"),
    "D_ep": ("distance", "average distance to targets D_ep", "Figs. 11-14, Average Distance to Targets vs Episode"),
}


def evaluate_reference(env_id: str, policy: str, episodes: int, seed: int = EVAL_SEED) -> dict[str, Any]:
    """
    Evaluate a scripted policy as :func:`~sb3_marl.experiments.run_one.evaluate_final` evaluates a model: the same
    env copies, seeded ``seed + k``.

    :param env_id: a warehouse id
    :param policy: ``random``, ``straight_line`` or ``planner``
    :param episodes: copy episodes
    :param seed: base seed
    :return: the episode count, the metric means and, for the planner, its sum of costs and lower bound
    """
    from sb3_marl.evaluation import ReferencePolicy, evaluate_episodes, random_policy, reference_policy
    from sb3_marl.vec_env import make_vec_env

    copies = max(1, min(EVAL_COPIES, episodes))
    env = make_vec_env(env_id, n_envs=copies, seed=seed)
    try:
        env.action_space.seed(seed)
        act: Any = random_policy(env) if policy == "random" else reference_policy(env, policy)
        result = evaluate_episodes(act, env, n_eval_episodes=episodes, deterministic=True, seed=seed)
    finally:
        env.close()
    summary = result.summary()
    out: dict[str, Any] = {"episodes": len(result.returns), "seed": seed, "mean_return": summary["mean_return"]}
    out.update({key: summary.get(key) for key in WAREHOUSE_METRICS})
    if isinstance(act, ReferencePolicy):
        out.update(act.summary())
    return out


def thrust_reach(config: Any) -> np.ndarray:
    """
    :param config: a ``WarehouseConfig``
    :return: per step t = 1..T, the largest displacement from rest after t steps at full thrust (SPEC 0.2's update:
        ``v <- v (1 - damping) + alpha dt u``, ``p <- p + v dt``, ``|u| <= 1``)
    """
    v, x, out = 0.0, 0.0, []
    for _ in range(config.max_cycles):
        v = v * (1.0 - config.damping) + config.alpha * config.dt
        x += v * config.dt
        out.append(x)
    return np.asarray(out)


def _distance_to_l1_ball(offset: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """:return: ``(..., T)`` Euclidean distance from ``offset`` ``(..., 2)`` to the L1 ball of each radius"""
    a, b = np.abs(offset[..., 0:1]), np.abs(offset[..., 1:2])
    x = np.clip((a - b + radius) / 2.0, 0.0, radius)  # closest point of the face x + y = r (x, y >= 0)
    gap = np.hypot(a - x, b - (radius - x))
    return np.where(a + b <= radius, 0.0, gap)


def d_ep_lower_bound(env_id: str, episodes: int, seed: int = EVAL_SEED) -> dict[str, float]:
    """
    A lower bound on ``D_ep`` for the evaluation episodes (the same copies and seeds as the evaluations): each AGV
    alone, from rest, no shelves, at full thrust toward its target, ``sum_t dist(g, reachable set after t steps)``.
    With the simplex action ``u = (right - left, up - down)`` the reachable set is an L1 ball (a diagonal is sqrt(2)
    slower); the ``l2`` figure allows any unit thrust (looser).

    :param env_id: a warehouse id
    :param episodes: copy episodes
    :param seed: base seed
    :return: ``D_ep_lower_bound`` (simplex thrust) and ``D_ep_lower_bound_l2``
    """
    from sb3_marl.vec_env import make_vec_env

    copies = max(1, min(EVAL_COPIES, episodes))
    env = make_vec_env(env_id, n_envs=copies, seed=seed)
    try:
        config = env.get_attr("config")[0]
        n = config.n_agents
        reach = thrust_reach(config)
        obs = env.reset()
        offsets = []
        for _ in range(-(-episodes // copies)):
            offsets.append(obs[:, 4:6].reshape(copies, n, 2))  # own target offset g_i - p_i (SPEC 1.3)
            for _ in range(config.max_cycles):  # the next episode's first observation follows the truncation
                obs, _, _, _ = env.step(np.stack([env.action_space.sample() for _ in range(env.num_envs)]))
    finally:
        env.close()
    offset = np.concatenate(offsets)[:episodes]  # (episodes, N, 2)
    l1 = _distance_to_l1_ball(offset, reach).sum(axis=-1).mean()
    l2 = np.maximum(np.linalg.norm(offset, axis=-1, keepdims=True) - reach, 0.0).sum(axis=-1).mean()
    return {"D_ep_lower_bound": float(l1), "D_ep_lower_bound_l2": float(l2)}


def reference_results(
    results: Path, scenarios: Sequence[str], episodes: int, seed: int = EVAL_SEED
) -> dict[str, dict[str, dict[str, Any]]]:
    """
    The reference policies on every scenario, cached in ``<results>/warehouse/reference.json`` (keyed by env id,
    policy, episodes and seed, so a change of any of them evaluates again).

    :param results: the results folder
    :param scenarios: scenarios
    :param episodes: copy episodes per evaluation
    :param seed: base seed
    :return: scenario -> policy -> summary
    """
    path = Path(results) / REFERENCE_FILE
    try:
        cache = json.loads(path.read_text())
    except (OSError, ValueError):
        cache = {}
    out: dict[str, dict[str, dict[str, Any]]] = {}
    changed = False
    for scenario in scenarios:
        for policy in REFERENCE_POLICIES:
            key = f"{warehouse_env_id(scenario)}|{policy}|{episodes}|{seed}"
            if key not in cache:
                cache[key] = evaluate_reference(warehouse_env_id(scenario), policy, episodes, seed)
                changed = True
            out.setdefault(scenario, {})[policy] = cache[key]
        key = f"{warehouse_env_id(scenario)}|{LOWER_BOUND}|{episodes}|{seed}"
        if key not in cache:
            bound = d_ep_lower_bound(warehouse_env_id(scenario), episodes, seed)
            cache[key] = {"D_ep": bound["D_ep_lower_bound"], "D_ep_l2": bound["D_ep_lower_bound_l2"]}
            changed = True
        out[scenario][LOWER_BOUND] = cache[key]
    if changed:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cache, indent=2, sort_keys=True) + "\n")
    return out


def episode_window(frame: pd.DataFrame, metric: str, end: int, window: int = CURVE_WINDOW) -> float | None:
    """
    :param frame: the training episodes of one run (one row per copy episode, in order)
    :param metric: a column
    :param end: the last episode (1-based) of the window
    :param window: episodes
    :return: the mean of ``metric`` over episodes ``end - window + 1 .. end`` (None if the run is shorter)
    """
    if len(frame) < end or metric not in frame:
        return None
    values = pd.to_numeric(frame[metric].iloc[end - window : end], errors="coerce")
    return float(values.mean()) if values.notna().any() else None


def episode_curve(frame: pd.DataFrame, metric: str, window: int = CURVE_WINDOW) -> np.ndarray:
    """:return: the trailing moving average of ``metric`` over ``window`` episodes, one value per episode"""
    values = pd.to_numeric(frame[metric], errors="coerce")
    return values.rolling(window, min_periods=1).mean().to_numpy(dtype=float)


def _number(value: Any) -> float:
    """:return: ``value`` as a float (nan if it is not a number)"""
    return float(value) if isinstance(value, int | float) else math.nan


def _mean_std(values: Sequence[float | None]) -> tuple[float, float, int]:
    data = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not data:
        return math.nan, math.nan, 0
    return float(np.mean(data)), float(np.std(data, ddof=1)) if len(data) > 1 else math.nan, len(data)


def fmt(mean: float, std: float, percent: bool = False, digits: int = 2) -> str:
    """:return: ``mean ± std`` (``%`` for rates; no std for one value), ``n/a`` without data"""
    if math.isnan(mean):
        return "n/a"
    scale, unit = (100.0, "%") if percent else (1.0, "")
    if math.isnan(std):
        return f"{mean * scale:.{digits}f}{unit}"
    return f"{mean * scale:.{digits}f} ± {std * scale:.{digits}f}{unit}"


#: Columns of the final (deterministic) evaluation: metric, title, percent.
EVAL_COLUMNS: tuple[tuple[str, str, bool], ...] = (
    ("D_ep", "D_ep", False),
    ("final_distance", "final dist.", False),
    ("arrival_rate", "arrival at T", True),
    ("first_arrival_step", "first arrival", False),
    ("lower_bound_steps", "lower bound", False),
    ("collisions_agv", "AGV-AGV", False),
    ("collisions_shelf", "AGV-shelf", False),
    ("reward_per_agent", "reward / agent", False),
)


def render_markdown(
    runs: Sequence[tuple[WarehouseRunSpec, Mapping[str, Any], pd.DataFrame | None]],
    references: Mapping[str, Mapping[str, Mapping[str, Any]]],
    scenarios: Sequence[str],
    names: Sequence[str],
    eval_episodes: int,
    pending: int = 0,
    missing: Sequence[str] = (),
) -> str:
    """
    :param runs: finished runs: spec, ``result.json``, training episodes (None if the CSV is gone)
    :param references: scenario -> reference policy -> evaluation summary
    :param scenarios: scenarios in table order
    :param names: methods in table order
    :param eval_episodes: episodes of the deterministic evaluations
    :param pending: runs of the grid without a result
    :param missing: methods whose algorithm is not registered
    :return: the ``warehouse.md`` text
    """
    seeds = sorted({int(result["seed"]) for _, result, _ in runs})
    lines = [
        "# Seed 000: AGV path planning in a smart warehouse",
        "",
        f"{len(runs)} training runs; seeds {seeds}. Evaluation: {eval_episodes} episodes, deterministic, on fixed seeds "
        f"(copy k seeded {EVAL_SEED} + k; the same episodes for every row). Learned rows: mean ± std over seeds.",
        f"**@{BAR_EPISODE}** = mean over training episodes {BAR_EPISODE - CURVE_WINDOW + 1}-{BAR_EPISODE} (sampled "
        f"actions, as in the paper's curves); **bar** = D_ep@{BAR_EPISODE} <= {BAR_D_EP:g} and arrival@{BAR_EPISODE} "
        f">= {100 * BAR_ARRIVAL:.0f}% (issue 7), checked on the deterministic evaluation too (eval bar). "
        "Collisions are agent-steps in contact per episode; lower bound = straight-line bound on the arrival step "
        "(mean over AGVs), first arrival = mean over the AGVs that arrived.",
        "",
        "| scenario | policy | config | seeds | episodes | D_ep@3000 | arrival@3000 | bar | "
        + " | ".join(title for _, title, _ in EVAL_COLUMNS)
        + " | eval bar | wall time / run | agent-steps/s |",
        "|" + "---|" * (8 + len(EVAL_COLUMNS) + 3),
    ]
    for scenario in scenarios:
        for policy, summary in references.get(scenario, {}).items():
            cells = [fmt(_number(summary.get(key)), math.nan, pct) for key, _, pct in EVAL_COLUMNS]
            extra = ""
            if policy == LOWER_BOUND:
                lines.append(
                    f"| {scenario} | D_ep lower bound (L2 thrust: {_number(summary.get('D_ep_l2')):.2f}) | bound | | | | | | "
                    + " | ".join([fmt(_number(summary.get("D_ep")), math.nan)] + ["" for _ in EVAL_COLUMNS[1:]])
                    + " | | | |"
                )
                continue
            if "plan_sum_of_costs" in summary:
                extra = f" (plan SoC {summary['plan_sum_of_costs']:.1f} / LB {summary.get('plan_lower_bound', math.nan):.1f})"
            lines.append(
                f"| {scenario} | `{policy}`{extra} | reference | | | | | | "
                + " | ".join(cells)
                + f" | {eval_bar(summary)} | | |"
            )
        for name in names:
            chosen = [(result, frame) for spec, result, frame in runs if spec.scenario == scenario and spec.row.name == name]
            if not chosen:
                continue
            row = WAREHOUSE_GRID[name]
            at_bar = {
                key: _mean_std([episode_window(f, key, BAR_EPISODE) if f is not None else None for _, f in chosen])
                for key in ("D_ep", "arrival_rate")
            }
            episodes = sorted({len(f) for _, f in chosen if f is not None})
            finals = [r.get("final_eval") or {} for r, _ in chosen]
            cells = [fmt(*_mean_std([f.get(key) for f in finals])[:2], pct) for key, _, pct in EVAL_COLUMNS]
            bar = "n/a"
            if at_bar["D_ep"][2]:
                bar = "yes" if at_bar["D_ep"][0] <= BAR_D_EP and at_bar["arrival_rate"][0] >= BAR_ARRIVAL else "no"
            mean_final = {key: _mean_std([f.get(key) for f in finals])[0] for key in ("D_ep", "arrival_rate")}
            wall = _mean_std([r.get("wall_time_s") for r, _ in chosen])
            speed = _mean_std([r.get("agent_steps_per_s") for r, _ in chosen])
            lines.append(
                f"| {scenario} | {row.label} `{name}` | {row.config} | {len(chosen)} | "
                f"{', '.join(map(str, episodes)) or 'n/a'} | "
                f"{fmt(*at_bar['D_ep'][:2])} | {fmt(*at_bar['arrival_rate'][:2], True)} | {bar} | "
                + " | ".join(cells)
                + f" | {eval_bar(mean_final)} | {fmt(wall[0] / 60, wall[1] / 60, digits=1)} min"
                + f" | {fmt(*speed[:2], digits=0)} |"
            )
    lines += ["", "## Notes", ""]
    for name in names:
        row = WAREHOUSE_GRID[name]
        lines.append(f"- {row.label} `{name}` ({row.config}) = `--algo {row.algo}`: {row.note}.")
    for spec, result, _ in runs:
        if result.get("note"):
            lines.append(f"- `{spec.name}`: {result['note']}.")
    lines.append(
        "- `straight_line`: dead-beat controller straight at the target, rounding shelves; `planner`: prioritized "
        "space-time A* (SoC = its plans' sum of costs, LB = the sum of single-AGV grid distances, env steps)."
    )
    lines.append(
        "- reward / agent is the reward the row trained on (eq. 1 plus the row's options, e.g. a collision penalty); "
        "D_ep, arrival and collisions are the same measure for every row."
    )
    lines.append(
        "- D_ep lower bound: every AGV alone, from rest, no shelves, full thrust toward its target (`d_ep_lower_bound`): "
        "the distance from the target to the set reachable after t steps, summed over the 25 steps. The simplex action "
        "makes that set an L1 ball (a diagonal is sqrt(2) slower); the L2 figure allows any unit thrust. Where it is above "
        f"the paper's D_ep <= {BAR_D_EP:g}, no policy meets the bar in this env (SPEC 0.2 physics, SPEC 1.3 action)."
    )
    lines.append(
        f"- Curves: `warehouse_reward.png` and `warehouse_distance.png`, moving average over {CURVE_WINDOW} training "
        "episodes, mean ± std over seeds, the reference policies' evaluation as dashed lines."
    )
    if missing:
        lines.append(f"- Not run (algorithm not registered): {', '.join(missing)}.")
    if pending:
        lines.append(f"- {pending} run(s) of the requested grid have no result yet (not run, failed or interrupted).")
    return "\n".join(lines) + "\n"


def eval_bar(summary: Mapping[str, Any]) -> str:
    """:return: ``yes`` / ``no``: the quality bar on a deterministic evaluation's D_ep and arrival rate"""
    d_ep, arrival = summary.get("D_ep"), summary.get("arrival_rate")
    if not isinstance(d_ep, int | float) or not isinstance(arrival, int | float) or math.isnan(d_ep):
        return "n/a"
    return "yes" if d_ep <= BAR_D_EP and arrival >= BAR_ARRIVAL else "no"


def load_frames(runs: Sequence[tuple[WarehouseRunSpec, Path]]) -> dict[str, pd.DataFrame | None]:
    """:return: run name -> its training episodes (None without ``episode_metrics.csv``)"""
    out: dict[str, pd.DataFrame | None] = {}
    for spec, run_dir in runs:
        path = run_dir / EPISODES_FILE
        out[spec.name] = read_episode_metrics(path) if path.is_file() else None
    return out


def plot_curves(
    runs: Sequence[tuple[WarehouseRunSpec, pd.DataFrame | None]],
    references: Mapping[str, Mapping[str, Mapping[str, Any]]],
    scenarios: Sequence[str],
    out_dir: Path,
    window: int = CURVE_WINDOW,
) -> list[Path]:
    """
    ``warehouse_reward.png`` and ``warehouse_distance.png``: the moving average over ``window`` training episodes
    against the episode, mean ± std over seeds, one line per method, one subplot per scenario.

    :param runs: finished runs and their training episodes
    :param references: scenario -> reference policy -> evaluation summary (dashed lines)
    :param scenarios: scenarios (subplots)
    :param out_dir: where the PNGs go
    :param window: episodes of the moving average
    :return: the PNG paths
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for metric, (suffix, ylabel, figures) in CURVES.items():
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), 4.5), squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            for name, row in WAREHOUSE_GRID.items():
                curves = [
                    episode_curve(frame, metric, window)
                    for spec, frame in runs
                    if frame is not None and spec.scenario == scenario and spec.row.name == name and metric in frame
                ]
                curves = [c for c in curves if len(c)]
                if not curves:
                    continue
                length = min(len(c) for c in curves)
                stack = np.stack([c[:length] for c in curves])
                x = np.arange(1, length + 1)
                mean = stack.mean(axis=0)
                (line,) = ax.plot(x, mean, label=f"{row.label} `{name}` ({row.config}), {len(curves)} seed(s)")
                if len(curves) > 1:
                    std = stack.std(axis=0, ddof=1)
                    ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2)
            for policy, style in (("straight_line", "--"), ("planner", ":"), (LOWER_BOUND, (0, (1, 4)))):
                value = references.get(scenario, {}).get(policy, {}).get(metric)
                if isinstance(value, int | float):
                    ax.axhline(value, color="gray", linestyle=style, linewidth=1, label=f"{policy} (eval)")
            if metric == "D_ep":
                ax.axhline(BAR_D_EP, color="red", linestyle="-.", linewidth=0.8, label=f"bar D_ep = {BAR_D_EP:g}")
            ax.axvline(BAR_EPISODE, color="black", linewidth=0.5, alpha=0.4)
            ax.set_title(scenario)
            ax.set_xlabel("episode")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
        fig.suptitle(f"{figures}\nmoving average over {window} episodes, mean ± std over seeds", fontsize=10)
        fig.tight_layout()
        path = Path(out_dir) / f"warehouse_{suffix}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
