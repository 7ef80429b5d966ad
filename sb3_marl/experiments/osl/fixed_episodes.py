"""
The evaluation of the large odor rooms (issue 24): the same fixed episodes for every method, learned or scripted.

Episode ``k`` is the first episode of copy ``k`` of a native VecEnv seeded ``seed`` (generator
``seeding.np_random(seed + k)``), the episodes of the calibration (:mod:`sb3_marl.experiments.osl.calibration`):
the source, the start, the plume and the sensor noise depend on ``k`` only, not on how long other episodes took.
The episodes are run :data:`~sb3_marl.experiments.osl.calibration.CHUNK` copies at a time, one episode per copy, and
each episode's first-success step is kept (``-1``: not found), from which the SR-vs-step-limit plot reads ``SR(T)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.evaluation import Policy, model_policy
from sb3_marl.experiments.osl.calibration import CHUNK, large_ids

#: How the episodes are drawn (recorded with every evaluation).
SEEDING = "episode k: the first episode of copy k of a native VecEnv seeded `seed` (generator seed + k)"


def uses_fixed_episodes(env_id: str) -> bool:
    """:return: whether an id is evaluated on the fixed episodes (the large rooms)"""
    return env_id in large_ids()


def first_episodes(policy: Policy, env: VecEnv) -> list[dict[str, Any]]:
    """
    Run every copy of ``env`` until its first episode ends (copies that finish early keep stepping, unrecorded).

    :param policy: a policy function ``(obs, state, episode_start, env) -> (actions, state)``
    :param env: a multi-agent VecEnv, seeded
    :return: per copy, in copy order, the env's ``metrics`` of its first episode
    """
    layout = env.layout  # type: ignore[attr-defined]
    found: list[dict[str, Any] | None] = [None] * layout.n_copies
    obs = env.reset()
    state = None
    episode_start = np.ones(env.num_envs, dtype=bool)
    while any(m is None for m in found):
        actions, state = policy(obs, state, episode_start, env)
        obs, _, episode_start, infos = env.step(actions)
        for copy in range(layout.n_copies):
            episode = infos[copy * layout.n_agents].get("episode")
            if episode is not None and found[copy] is None:
                found[copy] = dict(episode.get("metrics", {}))
    return [m for m in found if m is not None]


def evaluate_fixed(
    make_env: Callable[[int, int], VecEnv],
    make_policy: Callable[[VecEnv], Policy],
    n_episodes: int,
    seed: int,
    chunk: int = CHUNK,
) -> dict[str, Any]:
    """
    :param make_env: ``(n_copies, seed) -> VecEnv`` with copy ``j`` seeded ``seed + j``
    :param make_policy: the policy function for an env (built once per chunk)
    :param n_episodes: episodes
    :param seed: base seed
    :param chunk: copies stepped together
    :return: the env's summary (SR, ASS, ASS_all, efficiency, collisions; ``None`` for an undefined mean), the means of
        ``success``, ``steps`` and ``LB``, the step limit, the seeding and ``first_success`` per episode
    """
    from envs.odor_source import summarize

    start = time.time()
    metrics: list[dict[str, Any]] = []
    for begin in range(0, n_episodes, chunk):
        env = make_env(min(chunk, n_episodes - begin), seed + begin)
        try:
            env.seed(seed + begin)
            metrics += first_episodes(make_policy(env), env)
        finally:
            env.close()
    out: dict[str, Any] = {
        key: (None if isinstance(value, float) and math.isnan(value) else value) for key, value in summarize(metrics).items()
    }
    for key in ("success", "steps", "LB"):
        out[key] = float(np.mean([m[key] for m in metrics]))
    out.update(
        deterministic=True,
        seed=seed,
        seeding=SEEDING,
        max_cycles=int(metrics[0]["max_cycles"]),
        first_success=[int(m["steps"]) if m["success"] > 0 else -1 for m in metrics],
        wall_time_s=round(time.time() - start, 3),
    )
    return out


def evaluate_model_fixed(
    model_path: Path, env_id: str, n_episodes: int, seed: int, keys: Sequence[str] | None = None
) -> dict[str, Any]:
    """
    A saved model on the fixed episodes, deterministic, on the env it was trained on (its env kwargs, frame stack).

    :param model_path: the zip
    :param env_id: a large id
    :param n_episodes: episodes
    :param seed: base seed
    :param keys: unused (the odor env's summary is kept; the signature is ``run_one``'s evaluator's)
    :return: :func:`evaluate_fixed`'s summary
    """
    from sb3_marl.run_loading import env_for_model
    from sb3_marl.saving import load

    model = load(model_path, env=None, device="cpu")

    def make_env(n: int, s: int) -> VecEnv:
        return env_for_model(model_path, env_id, n_envs=n, seed=s)

    return evaluate_fixed(make_env, lambda env: model_policy(model, deterministic=True), n_episodes, seed)


def evaluate_heuristic_fixed(policy: str, env_id: str, n_episodes: int, seed: int) -> dict[str, Any]:
    """
    A heuristic on the fixed episodes.

    :param policy: ``random`` (its action space seeded with each chunk's seed) or a reference policy of the odor env
    :param env_id: a large id
    :param n_episodes: episodes
    :param seed: base seed
    :return: :func:`evaluate_fixed`'s summary
    """
    from sb3_marl.evaluation import random_policy, reference_policy
    from sb3_marl.vec_env import make_vec_env

    def make_env(n: int, s: int) -> VecEnv:
        env = make_vec_env(env_id, n_envs=n, seed=s)
        env.action_space.seed(s)
        return env

    def make_policy(env: VecEnv) -> Policy:
        return random_policy(env) if policy == "random" else reference_policy(env, policy)

    return evaluate_fixed(make_env, make_policy, n_episodes, seed)
