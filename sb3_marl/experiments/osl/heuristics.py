"""
The heuristic baselines of the odor grid, evaluated on the same fixed seeds as the learned models and cached in
``<results>/osl/heuristics/<policy>_<condition>.json``. In the large rooms they are evaluated on the fixed episodes
(:mod:`sb3_marl.experiments.osl.fixed_episodes`), the calibration's: a cell the calibration record already holds for
the same episodes is taken from it instead of run again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.run_base import EVAL_COPIES, write_json
from sb3_marl.experiments.osl.calibration import JSON_NAME, load_record, registered_kwargs
from sb3_marl.experiments.osl.fixed_episodes import SEEDING, evaluate_heuristic_fixed, uses_fixed_episodes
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

    if uses_fixed_episodes(OSL_CONDITIONS[condition]):
        summary = evaluate_heuristic_fixed(policy, OSL_CONDITIONS[condition], n_episodes, seed)
        summary.update(policy=policy, condition=condition, env_id=OSL_CONDITIONS[condition])
        return summary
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


def from_calibration(
    results: Path, policy: str, condition: str, n_episodes: int, seed: int = EVAL_SEED
) -> dict[str, Any] | None:
    """
    A large room's heuristic cell from the calibration record (``<results>/osl_large_calibration.json``), if its final
    stage ran the same episodes (count, base seed) up to the id's step limit or beyond.

    :return: SR, ASS, ASS_all and ``first_success`` within the id's step limit (η and collisions unknown), or None
    """
    env_id = OSL_CONDITIONS[condition]
    final = load_record(Path(results) / JSON_NAME).get("final", {})
    cell = final.get("cells", {}).get("registered", {}).get(env_id, {}).get(policy, {})
    limit = int(registered_kwargs(env_id).get("max_cycles", 300))
    same = final.get("episodes") == n_episodes and final.get("seed") == seed and int(final.get("max_steps", 0)) >= limit
    if not same or "first_success" not in cell:
        return None
    first = np.asarray(cell["first_success"], dtype=np.int64)
    first[first > limit] = -1
    found = first > 0
    return {
        "SR": float(found.mean()),
        "ASS": float(first[found].mean()) if found.any() else None,
        "ASS_all": float(np.where(found, first, limit).mean()),
        "efficiency": None,
        "collisions": None,
        "episodes": len(first),
        "seed": seed,
        "seeding": SEEDING,
        "max_cycles": limit,
        "first_success": first.tolist(),
        "policy": policy,
        "condition": condition,
        "env_id": env_id,
        "source": f"{JSON_NAME} (final stage)",
    }


def _to_run(results: Path, policy: str, condition: str, n_episodes: int) -> bool:
    """:return: whether a cell must be (re)evaluated: not stored, or a large room's cell of other episodes"""
    data = read_heuristic(results, policy, condition)
    if data is None or not uses_fixed_episodes(OSL_CONDITIONS[condition]):
        return data is None
    return data.get("episodes") != n_episodes or data.get("seed") != EVAL_SEED


def run_heuristics(
    results: Path, policies: Sequence[str], conditions: Sequence[str], n_episodes: int = 1000, echo: Any = print
) -> None:
    """
    Evaluate every (heuristic, condition) without a stored result (``heuristic_path``), writing it atomically; a large
    room's cell is also redone when it holds other episodes, and taken from the calibration record when it can be.

    :param results: the results folder
    :param policies: heuristic names
    :param conditions: conditions
    :param n_episodes: episodes per cell
    :param echo: where progress lines go
    """
    todo = [(p, c) for p in policies for c in conditions if _to_run(results, p, c, n_episodes)]
    echo(f"{len(policies) * len(conditions)} heuristic cells: {len(todo)} to evaluate")
    for k, (policy, condition) in enumerate(todo, 1):
        path = heuristic_path(results, policy, condition)
        path.parent.mkdir(parents=True, exist_ok=True)
        fixed = uses_fixed_episodes(OSL_CONDITIONS[condition])
        summary = from_calibration(results, policy, condition, n_episodes) if fixed else None
        if summary is None:
            summary = evaluate_heuristic(policy, condition, n_episodes)
        write_json(path, summary)
        ass = "n/a" if summary["ASS"] is None else f"{summary['ASS']:.1f}"
        where = f"from {summary['source']}" if "source" in summary else f"{summary['wall_time_s']:.0f} s"
        echo(
            f"[{k}/{len(todo)}] {policy} on {condition}: SR {100 * summary['SR']:.1f}%, ASS {ass}, "
            f"ASS_all {summary['ASS_all']:.1f} ({where})"
        )


def read_heuristic(results: Path, policy: str, condition: str) -> dict[str, Any] | None:
    """:return: a stored heuristic evaluation, or None"""
    try:
        data = json.loads(heuristic_path(results, policy, condition).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
