"""
Success rate against the step limit (seed 001's odor room): who finds the source how fast.

Each method's episodes are run once at the largest step limit and each episode's first-success step is kept (``-1``:
not found); ``SR(T)`` is then the share of episodes found within ``T`` decisions, for every ``T`` at once. A heuristic's
first-success steps come from :func:`sb3_marl.experiments.osl.calibration.first_success_steps`; a learned model's from
its evaluation episodes' ``metrics`` (:func:`first_success_from_metrics`), so both draw on the same axes. The
large rooms' study (``osl --conditions large_*``) draws its learned methods beside the heuristics, each as the mean
over its training seeds of their ``SR(T)`` with a band of ± one standard deviation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.plots import pyplot, save_figure

#: Line style per method name; other names get matplotlib's default cycle.
STYLES: dict[str, dict[str, Any]] = {
    "surge_cast": {"color": "tab:blue", "label": "surge-cast"},
    "chemotaxis": {"color": "tab:green", "label": "chemotaxis"},
    "sweep": {"color": "tab:gray", "linestyle": "--", "label": "sweep (blind)"},
    "random": {"color": "tab:olive", "linestyle": "--", "label": "random walk"},
    "ppo": {"color": "tab:red", "label": "PPO"},
    "ppo_av": {"color": "tab:orange", "label": "PPO+AV"},
    "ppo_w": {"color": "tab:purple", "label": "PPO+W"},
    "avwppo": {"color": "black", "label": "AVW-PPO"},
}


def sr_curve(first_success: Sequence[int] | np.ndarray, max_steps: int) -> np.ndarray:
    """
    :param first_success: per episode, the decision at which the source was first found (``-1``: never)
    :param max_steps: the largest step limit
    :return: ``SR(T)`` for ``T = 0 .. max_steps`` (share of all episodes found within ``T`` decisions)
    """
    first = np.asarray(first_success, dtype=np.int64)
    if first.size == 0:
        return np.zeros(max_steps + 1)
    found = first[(first > 0) & (first <= max_steps)]
    counts = np.bincount(found, minlength=max_steps + 1)[: max_steps + 1]
    return np.cumsum(counts) / first.size


def first_success_from_metrics(metrics: Sequence[Mapping[str, Any]]) -> list[int]:
    """
    :param metrics: the env's end-of-episode ``metrics`` of an evaluation (``success``, ``steps``), run with the step
        limit set to the largest ``T`` of the plot
    :return: per episode, the first-success step (``-1``: not found)
    """
    return [int(m["steps"]) if m.get("success", 0) > 0 else -1 for m in metrics]


def plot_sr_vs_steps(
    curves: Mapping[str, Mapping[str, Sequence[int] | np.ndarray]],
    path: Path,
    max_steps: int,
    step_limits: Mapping[str, int] | None = None,
    title: str | None = None,
    learned: Mapping[str, Mapping[str, Sequence[Sequence[int]]]] | None = None,
) -> Path:
    """
    One panel per env id, one line per method, the legend outside the panels.

    :param curves: env id -> method -> first-success steps of its episodes (one evaluation: a heuristic)
    :param path: the PNG to write
    :param max_steps: right end of the step axis
    :param step_limits: env id -> its step limit (a dotted vertical line), if any
    :param title: the figure's title
    :param learned: env id -> method -> per training seed, the first-success steps of its episodes: the mean over
        seeds of ``SR(T)``, ± one standard deviation as a band
    :return: ``path``
    """
    plt = pyplot()
    learned = learned or {}
    ids = list(dict.fromkeys([*curves, *learned]))
    n_cols = min(3, max(1, len(ids)))
    n_rows = -(-len(ids) // n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.2 * n_cols, 3.2 * n_rows), sharex=True, sharey=True, squeeze=False)
    steps = np.arange(max_steps + 1)
    handles: dict[str, Any] = {}
    for ax, env_id in zip(axes.ravel(), ids, strict=False):
        runs = learned.get(env_id, {})
        sizes = sorted({len(first) for first in curves.get(env_id, {}).values()} | {len(f) for r in runs.values() for f in r})
        for method, seeds in runs.items():
            style = dict(STYLES.get(method, {"label": method}))
            srs = 100 * np.array([sr_curve(first, max_steps) for first in seeds])
            mean = srs.mean(axis=0)
            (line,) = ax.plot(steps, mean, linewidth=1.8, **style)
            if len(seeds) > 1:
                std = srs.std(axis=0, ddof=1)
                ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.15, linewidth=0)
            handles.setdefault(style["label"], line)
        for method, first in curves.get(env_id, {}).items():
            style = dict(STYLES.get(method, {"label": method}))
            (line,) = ax.plot(steps, 100 * sr_curve(first, max_steps), linewidth=1.6, **style)
            handles.setdefault(style["label"], line)
        episodes = "/".join(str(n) for n in sizes)
        ax.text(0.98, 0.03, f"{episodes} episodes", transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.4")
        if step_limits and env_id in step_limits:
            handles.setdefault("the id's step limit", ax.axvline(step_limits[env_id], color="0.3", linestyle=":", linewidth=1))
        for level in (50, 80):
            handles.setdefault("50 % and 80 % (the bars)", ax.axhline(level, color="0.8", linewidth=0.8, zorder=0))
        ax.set_title(env_id, fontsize=9)
        ax.set_xlim(0, max_steps)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes.ravel()[len(ids) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("step limit T (decisions, 0.5 s each)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("SR(T): found within T (%)", fontsize=8)
    fig.legend(list(handles.values()), list(handles), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=120, bbox_inches="tight")
    return path
