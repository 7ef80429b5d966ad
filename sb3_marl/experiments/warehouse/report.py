"""
``warehouse.md`` (seed 000): the final metrics of the learned rows beside the reference policies and the
straight-line lower bound, with the quality bar at episode 3000.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.grid import EVAL_SEED, RunSpec
from sb3_marl.experiments.core.metrics import read_episode_metrics
from sb3_marl.experiments.core.run_base import EPISODES_FILE
from sb3_marl.experiments.warehouse.grid import BAR_ARRIVAL, BAR_D_EP, BAR_EPISODE, CURVE_WINDOW, WAREHOUSE_GRID
from sb3_marl.experiments.warehouse.references import LOWER_BOUND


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
    runs: Sequence[tuple[RunSpec, Mapping[str, Any], pd.DataFrame | None]],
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


def load_frames(runs: Sequence[tuple[RunSpec, Path]]) -> dict[str, pd.DataFrame | None]:
    """:return: run name -> its training episodes (None without ``episode_metrics.csv``)"""
    out: dict[str, pd.DataFrame | None] = {}
    for spec, run_dir in runs:
        path = run_dir / EPISODES_FILE
        out[spec.name] = read_episode_metrics(path) if path.is_file() else None
    return out
