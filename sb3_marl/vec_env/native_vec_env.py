"""
Native VecEnv: the package's envs step all copies in one call of their batched numpy core.

SuperSuit steps copies one by one in Python; a batched core steps ``(n_copies, n_agents)`` arrays at once. The
contract is the SuperSuit path's (``MultiAgentVecEnv``), and for the same seeds and actions both give the same
observations, rewards, dones and infos (``tests/test_native_vec_env.py``): copy ``k`` draws from its own generator
seeded ``seed + k``, exactly as the k-th PettingZoo copy does. For speed, the agents of a copy share one info dict,
reused from step to step while nothing happens in that copy: treat step infos as read-only (done slots get their
own dicts). A core whose ``copy_infos`` gives a list of dicts per copy (one per agent) gives every slot its own.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import pettingzoo
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from sb3_marl.vec_env.base import MultiAgentVecEnv, StepReturn
from sb3_marl.vec_env.env_factory import env_class_of
from sb3_marl.vec_env.layout import AgentLayout


class BatchedCore(Protocol):
    """What a native env's core provides (see ``envs.defense_attack.scenario.DefenseAttackCore``)."""

    n_copies: int
    config: Any

    def reset(self, copies: np.ndarray, rngs: list[np.random.Generator]) -> None: ...
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def observations(self) -> np.ndarray: ...
    def copy_infos(self) -> list[dict[str, Any]] | list[list[dict[str, Any]]]: ...
    def metrics(self, copies: np.ndarray) -> list[dict[str, Any]]: ...


def native_env_class(env_id: str) -> Any | None:
    """
    :param env_id: a registered parallel env id
    :return: the env class if it has a batched core (``make_core``), else ``None``
    """
    entry = env_class_of(env_id)
    return entry if callable(getattr(entry, "make_core", None)) else None


class NativeVecEnv(MultiAgentVecEnv):
    """
    :param env_id: a registered env id whose entry point is a class with ``make_core`` and ``make_renderer``
    :param n_copies: number of env copies
    :param env_kwargs: keyword arguments of the env (added to the registered ones); ``render_mode`` is kept here
    :param learners: agent or team names that learn (``None``: all)
    :param monitor_dir: folder for a ``monitor.csv`` with one row per copy episode
    """

    def __init__(
        self,
        env_id: str,
        n_copies: int = 1,
        env_kwargs: dict[str, Any] | None = None,
        learners: Any = None,
        monitor_dir: str | None = None,
    ) -> None:
        env_class = native_env_class(env_id)
        if env_class is None:
            raise ValueError(f"{env_id!r} has no batched core: use the SuperSuit path (native=False)")
        if n_copies < 1:
            raise ValueError(f"n_copies (the number of env copies, rl-zoo's n_envs) must be >= 1, got {n_copies}")
        kwargs = {**pettingzoo.spec("parallel", env_id).kwargs, **(env_kwargs or {})}
        render_mode = kwargs.pop("render_mode", None)
        self._env_class = env_class
        self.core: BatchedCore = env_class.make_core(n_copies, **kwargs)
        agents = list(self.core.config.agents)
        layout = AgentLayout.from_agents(n_copies, agents, learners)
        obs_space: spaces.Space = self.core.config.observation_space()
        act_space: spaces.Space = self.core.config.action_space()
        super().__init__(layout, obs_space, act_space, render_mode, monitor_dir, env_id)
        self.scenario["vec_env_kwargs"] = {}
        self._rngs = [seeding.np_random(None)[0] for _ in range(n_copies)]
        self._all = np.arange(n_copies)
        self._renderer: Any = None
        self._actions: np.ndarray | None = None
        n = layout.n_agents
        self._action_shape = (n_copies, n, *act_space.shape) if act_space.shape else (n_copies, n)

    def reset(self) -> np.ndarray:
        """:return: first observations of every slot"""
        self._check_open()
        seed = self._take_seed()
        if seed is not None:
            self._rngs = [seeding.np_random(seed + k)[0] for k in range(self.layout.n_copies)]
        self.core.reset(self._all, self._rngs)
        if self._renderer is not None:
            self._renderer.reset()
        self._after_reset([{} for _ in range(self.num_envs)])
        return self.core.observations().reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: one action per slot"""
        self._check_open()
        self._actions = np.asarray(actions).reshape(self._action_shape)

    def step_wait(self) -> StepReturn:
        """:return: observations, rewards, bool dones and infos of every slot (auto-reset per copy)"""
        assert self._actions is not None, "call step_async() before step_wait()"
        n = self.layout.n_agents
        rewards, terminated, truncated = self.core.step(self._actions)
        obs = self.core.observations()
        per_copy: list[Any] = list(self.core.copy_infos())
        done = terminated | truncated
        per_agent = bool(per_copy) and isinstance(per_copy[0], list)  # a core may give each agent its own dict
        infos: list[dict[str, Any]] = [{}] * self.num_envs
        if per_agent:
            infos = [info for agents in per_copy for info in agents]
        else:
            for j in range(n):  # the agents of a copy share its step info
                infos[j::n] = per_copy
        if done.any():
            finished = np.flatnonzero(done)
            for b, metrics in zip(finished, self.core.metrics(finished), strict=True):
                for j in range(n):
                    base: dict[str, Any] = per_copy[b][j] if per_agent else per_copy[b]
                    infos[b * n + j] = {**base, "metrics": metrics, "terminal_observation": obs[b, j]}
            self.core.reset(finished, self._rngs)
            obs = obs.copy()
            obs[finished] = self.core.observations()[finished]
            if self._renderer is not None and done[0]:
                self._renderer.reset()
        dones, infos = self._postprocess(
            rewards.reshape(-1), np.repeat(terminated, n), np.repeat(truncated, n), infos, fresh_done_infos=True
        )
        return obs.reshape(self.num_envs, -1), rewards.reshape(-1), dones, infos

    def _copy_envs(self, indices: VecEnvIndices) -> list[Any]:
        """``get_attr`` answers from the core (``config``, ``n_copies``, ...), the same object for every slot."""
        return [self.core for _ in self._get_indices(indices)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """:return: copy 0's frame (``rgb_array``), or ``None`` after drawing the window (``human``)"""
        self._check_open()
        if self._render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = self._env_class.make_renderer(self.core.config, self._render_mode)
        return self._renderer.draw(self.core, 0)

    def get_images(self) -> list[np.ndarray | None]:
        """:return: copy 0's frame"""
        return [self.render()]

    def _close_backend(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
