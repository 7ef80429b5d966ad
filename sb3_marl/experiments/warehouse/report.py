"""
``warehouse.md`` (seed 000): the final metrics of the learned rows beside the reference policies and the
straight-line lower bound, ``D_ep / lower bound`` for every row, and the quality bars of issue 19
(:mod:`~sb3_marl.experiments.warehouse.bars`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.grid import EVAL_SEED, RunSpec
from sb3_marl.experiments.warehouse.bars import Check, best_checks, paper_checks, verdict
from sb3_marl.experiments.warehouse.blocks import block_value, load_blocks
from sb3_marl.experiments.warehouse.grid import BAR_EPISODE, CURVE_WINDOW, PAPER_EPISODES, WAREHOUSE_GRID
from sb3_marl.experiments.warehouse.references import LOWER_BOUND, REFERENCE_POLICIES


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


@dataclass(frozen=True)
class LearnedRow:
    """
    A method's runs in one scenario, summarised over seeds.

    :param name: the grid row
    :param seeds: runs
    :param episodes: the runs' training episode counts
    :param final: metric -> (mean, std) over seeds of the final evaluation
    :param at_bar: metric -> (mean, std) over seeds of the training window ending at episode 3000
    :param d_ep_end: mean over seeds of the training D_ep window ending at episode 5000 (nan: shorter runs)
    :param wall: (mean, std) minutes per run
    :param speed: (mean, std) agent-steps/s
    """

    name: str
    seeds: int
    episodes: list[int]
    final: dict[str, tuple[float, float]]
    at_bar: dict[str, tuple[float, float]]
    d_ep_end: float
    wall: tuple[float, float]
    speed: tuple[float, float]

    @property
    def means(self) -> dict[str, float]:
        """:return: metric -> mean over seeds of the final evaluation"""
        return {key: mean for key, (mean, _) in self.final.items()}


def learned_row(name: str, chosen: Sequence[tuple[Mapping[str, Any], pd.DataFrame | None]]) -> LearnedRow:
    """:return: the summary of one method's runs (``result.json``, training blocks) in one scenario"""
    finals = [r.get("final_eval") or {} for r, _ in chosen]
    keys = {key for key, _, _ in EVAL_COLUMNS}

    def window(metric: str, end: int) -> list[float | None]:
        return [block_value(b, metric, end) for _, b in chosen]

    wall = _mean_std([r.get("wall_time_s") for r, _ in chosen])
    return LearnedRow(
        name=name,
        seeds=len(chosen),
        episodes=sorted({int(b["episode"].iloc[-1]) for _, b in chosen if b is not None and len(b)}),
        final={key: _mean_std([f.get(key) for f in finals])[:2] for key in keys},
        at_bar={key: _mean_std(window(key, BAR_EPISODE))[:2] for key in ("D_ep", "arrival_rate")},
        d_ep_end=_mean_std(window("D_ep", PAPER_EPISODES))[0] if all(b is not None for _, b in chosen) else math.nan,
        wall=(wall[0] / 60, wall[1] / 60),
        speed=_mean_std([r.get("agent_steps_per_s") for r, _ in chosen])[:2],
    )


def _ratio(d_ep: float, bound: float) -> str:
    return f"{d_ep / bound:.2f}" if math.isfinite(d_ep) and math.isfinite(bound) and bound > 0 else "n/a"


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
    :param runs: finished runs: spec, ``result.json``, training blocks (None without training episodes)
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
        "actions, as in the paper's curves). **D_ep / LB** = D_ep over the D_ep lower bound of the scenario. "
        "Collisions are agent-steps in contact per episode; lower bound = straight-line bound on the arrival step "
        "(mean over AGVs), first arrival = mean over the AGVs that arrived.",
        "",
        "| scenario | policy | config | seeds | episodes | D_ep@3000 | arrival@3000 | D_ep / LB | "
        + " | ".join(title for _, title, _ in EVAL_COLUMNS)
        + " | wall time / run | agent-steps/s |",
        "|" + "---|" * (8 + len(EVAL_COLUMNS) + 2),
    ]
    learned: dict[str, list[LearnedRow]] = {}
    for scenario in scenarios:
        refs = references.get(scenario, {})
        bound = _number(refs.get(LOWER_BOUND, {}).get("D_ep"))
        for policy, summary in refs.items():
            if policy == LOWER_BOUND:
                lines.append(
                    f"| {scenario} | D_ep lower bound (L2 thrust: {_number(summary.get('D_ep_l2')):.2f}) | bound | | | | | "
                    + " | ".join(["1.00", fmt(_number(summary.get("D_ep")), math.nan)] + ["" for _ in EVAL_COLUMNS[1:]])
                    + " | | |"
                )
                continue
            cells = [fmt(_number(summary.get(key)), math.nan, pct) for key, _, pct in EVAL_COLUMNS]
            extra = ""
            if "plan_sum_of_costs" in summary:
                extra = f" (plan SoC {summary['plan_sum_of_costs']:.1f} / LB {summary.get('plan_lower_bound', math.nan):.1f})"
            lines.append(
                f"| {scenario} | `{policy}`{extra} | reference | | | | | {_ratio(_number(summary.get('D_ep')), bound)} | "
                + " | ".join(cells)
                + " | | |"
            )
        for name in names:
            chosen = [(result, frame) for spec, result, frame in runs if spec.scenario == scenario and spec.row.name == name]
            if not chosen:
                continue
            row, agg = WAREHOUSE_GRID[name], learned_row(name, chosen)
            learned.setdefault(scenario, []).append(agg)
            cells = [fmt(*agg.final[key], pct) for key, _, pct in EVAL_COLUMNS]
            lines.append(
                f"| {scenario} | {row.label} `{name}` | {row.config} | {agg.seeds} | "
                f"{', '.join(map(str, agg.episodes)) or 'n/a'} | "
                f"{fmt(*agg.at_bar['D_ep'])} | {fmt(*agg.at_bar['arrival_rate'], True)} | "
                f"{_ratio(agg.final['D_ep'][0], bound)} | "
                + " | ".join(cells)
                + f" | {fmt(*agg.wall, digits=1)} min | {fmt(*agg.speed, digits=0)} |"
            )
    lines += render_bars(learned, references, scenarios)
    lines += ["", "## Notes", ""]
    for name in names:
        row = WAREHOUSE_GRID[name]
        lines.append(f"- {row.label} `{name}` ({row.config}) = `--algo {row.algo}`: {row.note}.")
    notes: dict[str, list[str]] = {}  # a run's note -> the runs that carry it
    for spec, result, _ in runs:
        if result.get("note"):
            notes.setdefault(str(result["note"]), []).append(f"`{spec.name}`")
    lines += [f"- {', '.join(names)}: {note}." for note, names in notes.items()]
    lines += NOTES
    if missing:
        lines.append(f"- Not run (algorithm not registered): {', '.join(missing)}.")
    if pending:
        lines.append(f"- {pending} run(s) of the requested grid have no result yet (not run, failed or interrupted).")
    return "\n".join(lines) + "\n"


def _bar_table(title: str, rows: list[tuple[str, str, list[Check]]]) -> list[str]:
    """:return: a Markdown table: scenario, method, one column per check, the verdict"""
    if not rows:
        return []
    titles = [check.title for check in rows[0][2]]
    out = ["", title, "", "| scenario | method | " + " | ".join(titles) + " | all met |", "|" + "---|" * (len(titles) + 3)]
    for scenario, method, checks in rows:
        out.append(f"| {scenario} | {method} | " + " | ".join(c.cell for c in checks) + f" | {verdict(checks)} |")
    return out


def _seeds(n: int) -> str:
    return f"{n} seed" + ("s" if n != 1 else "")


def render_bars(
    learned: Mapping[str, Sequence[LearnedRow]],
    references: Mapping[str, Mapping[str, Mapping[str, Any]]],
    scenarios: Sequence[str],
) -> list[str]:
    """:return: the quality-bar section: the best learned method per scenario, and every MADDPG row"""
    best, paper = [], []
    for scenario in scenarios:
        rows, refs = learned.get(scenario, []), references.get(scenario, {})
        refs_eval = {p: {k: _number(v) for k, v in refs.get(p, {}).items()} for p in REFERENCE_POLICIES}
        scored = [r for r in rows if math.isfinite(r.final["D_ep"][0])]
        if scored:
            top = min(scored, key=lambda r: r.final["D_ep"][0])
            best.append((scenario, f"`{top.name}` ({_seeds(top.seeds)})", best_checks(top.means, refs_eval)))
        for r in rows:
            if WAREHOUSE_GRID[r.name].label == "MADDPG":
                checks = paper_checks(r.means, r.at_bar["D_ep"][0], r.d_ep_end, refs_eval)
                paper.append((scenario, f"`{r.name}` ({_seeds(r.seeds)})", checks))
    lines = ["", "## Quality bars (issue 19)"]
    lines += _bar_table("The best learned method per scenario (lowest mean D_ep), on the references' episodes:", best)
    lines += _bar_table(
        f"The paper's algorithm: converged = mean training D_ep@{BAR_EPISODE} within 5% of D_ep@{PAPER_EPISODES} "
        "(n/a: no training curve or a shorter run):",
        paper,
    )
    return lines


NOTES = [
    "- `straight_line`: dead-beat controller straight at the target, rounding shelves; `planner`: prioritized "
    "space-time A* (SoC = its plans' sum of costs, LB = the sum of single-AGV grid distances, env steps).",
    "- reward / agent is the reward the row trained on (eq. 1 plus the row's options, e.g. a collision penalty); "
    "D_ep, arrival and collisions are the same measure for every row.",
    "- D_ep lower bound: every AGV alone, from rest, no shelves, full thrust toward its target (`d_ep_lower_bound`): "
    "the distance from the target to the set reachable after t steps, summed over the 25 steps. The simplex action "
    "makes that set an L1 ball (a diagonal is sqrt(2) slower); the L2 figure allows any unit thrust. No policy does "
    "better in this env (SPEC 0.2 physics, SPEC 1.3 action); D_ep / LB <= 1.2 in the small layouts is the goal "
    "beyond issue 19.",
    f"- Curves: `warehouse_reward.png` and `warehouse_distance.png`, mean over blocks of {CURVE_WINDOW} training "
    "episodes (the moving average at each block's end), mean ± std over seeds, the reference policies' evaluation as "
    "dashed lines. A run folder keeps the blocks (`episode_blocks.csv`); runs from before the blocks were kept have "
    "no curve and no @3000 figures here.",
]


def load_run_blocks(runs: Sequence[tuple[RunSpec, Path]]) -> dict[str, pd.DataFrame | None]:
    """:return: run name -> its training blocks (:func:`~sb3_marl.experiments.warehouse.blocks.load_blocks`)"""
    return {spec.name: load_blocks(run_dir) for spec, run_dir in runs}
