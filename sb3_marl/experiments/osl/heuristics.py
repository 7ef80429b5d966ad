"""
The heuristic baselines of the odor grid, evaluated on the same fixed seeds as the learned models and cached in
``<results>/osl/heuristics/<policy>_<condition>.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.run_base import EVAL_COPIES, write_json
from sb3_marl.experiments.osl.grid import OSL_CONDITIONS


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
