"""The paper's Figs. 7-14: ``warehouse_reward.png`` and ``warehouse_distance.png``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_marl.experiments.core.grid import RunSpec
from sb3_marl.experiments.core.plots import finish_figure, label_axes, pyplot
from sb3_marl.experiments.warehouse.blocks import EPISODE
from sb3_marl.experiments.warehouse.grid import BAR_EPISODE, CURVE_WINDOW, WAREHOUSE_GRID
from sb3_marl.experiments.warehouse.references import LOWER_BOUND

#: The curves: metric -> (file suffix, y label, the paper's figures).
CURVES: dict[str, tuple[str, str, str]] = {
    "reward_per_agent": ("reward", "episode reward per agent", "Figs. 7-10, Reward vs Episode"),
    "D_ep": ("distance", "average distance to targets D_ep", "Figs. 11-14, Average Distance to Targets vs Episode"),
}


def plot_curves(
    runs: Sequence[tuple[RunSpec, pd.DataFrame | None]],
    references: Mapping[str, Mapping[str, Mapping[str, Any]]],
    scenarios: Sequence[str],
    out_dir: Path,
    window: int = CURVE_WINDOW,
) -> list[Path]:
    """
    ``warehouse_reward.png`` and ``warehouse_distance.png``: the mean over blocks of ``window`` training episodes
    against the episode, mean ± std over seeds, one line per method, one subplot per scenario.

    :param runs: finished runs and their training blocks (:mod:`~sb3_marl.experiments.warehouse.blocks`)
    :param references: scenario -> reference policy -> evaluation summary (dashed lines)
    :param scenarios: scenarios (subplots)
    :param out_dir: where the PNGs go
    :param window: episodes per block
    :return: the PNG paths
    """
    plt = pyplot()
    paths = []
    for metric, (suffix, ylabel, figures) in CURVES.items():
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), 4.5), squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            for index, (name, row) in enumerate(WAREHOUSE_GRID.items()):
                chosen = [
                    blocks
                    for spec, blocks in runs
                    if blocks is not None and spec.scenario == scenario and spec.row.name == name and metric in blocks
                ]
                chosen = [b for b in chosen if len(b)]
                if not chosen:
                    continue
                length = min(len(b) for b in chosen)
                stack = np.stack([b[metric].to_numpy(dtype=float)[:length] for b in chosen])
                curves = list(stack)
                x = chosen[0][EPISODE].to_numpy()[:length]
                mean = stack.mean(axis=0)
                label = f"{row.label} `{name}` ({row.config}), {len(curves)} seed(s)"
                (line,) = ax.plot(x, mean, color=f"C{index}", label=label)  # a method keeps its colour in every panel
                if len(curves) > 1:
                    std = stack.std(axis=0, ddof=1)
                    ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2)
            for policy, style in (("straight_line", "--"), ("planner", ":"), (LOWER_BOUND, (0, (1, 4)))):
                value = references.get(scenario, {}).get(policy, {}).get(metric)
                if isinstance(value, int | float):
                    ax.axhline(value, color="gray", linestyle=style, linewidth=1, label=f"{policy} (eval)")
            ax.axvline(BAR_EPISODE, color="black", linewidth=0.5, alpha=0.4)
            label_axes(ax, scenario, "episode", ylabel, 7)
        title = f"{figures}\nmean over blocks of {window} episodes, mean ± std over seeds"
        paths.append(finish_figure(fig, title, Path(out_dir) / f"warehouse_{suffix}.png"))
    return paths
