"""
The reference policies of the warehouse (random, straight line, planner) evaluated as the trained models are, and the
straight-line lower bound on ``D_ep``; cached in ``<results>/warehouse/reference.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.run_base import EVAL_COPIES
from sb3_marl.experiments.warehouse.grid import WAREHOUSE_METRICS, warehouse_env_id

#: The reference policies of the env, evaluated on the same seeds as the trained models.
REFERENCE_POLICIES: tuple[str, ...] = ("random", "straight_line", "planner")
#: The row of :func:`d_ep_lower_bound` among the references.
LOWER_BOUND = "lower_bound"
#: Cache of the reference evaluations, inside the results folder.
REFERENCE_FILE = Path("warehouse") / "reference.json"


def evaluate_reference(env_id: str, policy: str, episodes: int, seed: int = EVAL_SEED) -> dict[str, Any]:
    """
    Evaluate a scripted policy as :func:`~sb3_marl.experiments.core.run_one.evaluate_final` evaluates a model: the same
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
