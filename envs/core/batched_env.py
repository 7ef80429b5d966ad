"""
The PettingZoo ``ParallelEnv`` shared by the package's envs: one copy of a batched numpy core.

Each env (defense and attack, warehouse, odor source) is a config dataclass plus a core that steps ``n_copies`` games
at once; the package's native VecEnv steps many copies of the same core through ``make_core``, and this class serves
one copy with PettingZoo's API. A subclass names its config and core classes, its renderer and its reference policies.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv


class BatchedParallelEnv(ParallelEnv):
    """
    PettingZoo ParallelEnv over one copy of a batched core; every keyword is a field of ``config_class``.

    The core provides ``reset(copies, rngs)``, ``step(actions) -> (rewards, terminated, truncated)`` over
    ``(n_copies, n_agents, ...)`` arrays, ``observations()``, ``metrics(copies)`` and either ``agent_infos()`` (one
    dict per agent) or ``copy_infos()`` (one dict per copy, given to every agent).

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``config_class`` fields
    """

    #: The config dataclass and the batched core of the env.
    config_class: ClassVar[type]
    core_class: ClassVar[type]
    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy NAME``).
    reference_policies: ClassVar[dict[str, Any]] = {}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        keys = self.config_keys()
        unknown = sorted(set(kwargs) - set(keys))
        if unknown:
            raise TypeError(f"{type(self).__name__} got unknown keywords {unknown}; valid: {', '.join(keys)}")
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.config = self.config_class(**kwargs)
        self.render_mode = render_mode
        self.core = self.core_class(self.config, n_copies=1)
        self.possible_agents = list(self.config.agents)
        self.agents: list[str] = []
        obs_space = self.config.observation_space()
        act_space = self.config.action_space()
        self._observation_spaces = {a: obs_space for a in self.possible_agents}
        self._action_spaces = {a: act_space for a in self.possible_agents}
        self._renderer: Any = None
        self.np_random, _ = seeding.np_random(None)

    @classmethod
    def config_keys(cls) -> tuple[str, ...]:
        """:return: the constructor keywords of the task (everything but ``render_mode``)"""
        return tuple(f.name for f in fields(cls.config_class) if f.init)

    @classmethod
    def make_core(cls, n_copies: int, **kwargs: Any) -> Any:
        """
        The batched core behind the native VecEnv (``sb3_marl.make_vec_env`` uses it for this env's ids).

        :param n_copies: number of copies
        :param kwargs: ``config_class`` fields
        :return: the core
        """
        return cls.core_class(cls.config_class(**kwargs), n_copies)

    @staticmethod
    def make_renderer(config: Any, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (subclasses import theirs here)"""
        raise NotImplementedError

    def observation_space(self, agent: str) -> spaces.Space:
        """:return: the agent's observation space"""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """:return: the agent's action space"""
        return self._action_spaces[agent]

    def _infos(self) -> list[dict[str, Any]]:
        """:return: one fresh info dict per agent of the copy"""
        if hasattr(self.core, "agent_infos"):
            return [dict(info) for info in self.core.agent_infos()[0]]
        shared = self.core.copy_infos()[0]
        return [dict(shared) for _ in self.agents]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        """
        :param seed: seed of this env's generator (``None``: continue it)
        :param options: unused
        :return: observations and infos (per-agent readings for cores that give them, else empty)
        """
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self.core.reset(np.array([0]), [self.np_random])
        self.agents = list(self.possible_agents)
        if self._renderer is not None:
            self._renderer.reset()
        obs = self.core.observations()[0]
        infos = self._infos() if hasattr(self.core, "agent_infos") else [{} for _ in self.agents]
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: infos[i] for i, a in enumerate(self.agents)}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """
        :param actions: one action per agent
        :return: PettingZoo's parallel step tuple
        """
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        stacked = np.stack([np.asarray(actions[a]) for a in self.agents])[None]
        rewards, terminated, truncated = self.core.step(stacked)
        obs = self.core.observations()[0]
        infos = self._infos()
        done = bool(terminated[0] or truncated[0])
        if done:
            metrics = self.core.metrics(np.array([0]))[0]
            for info in infos:
                info["metrics"] = metrics
        out = (
            {a: obs[i] for i, a in enumerate(self.agents)},
            {a: float(rewards[0, i]) for i, a in enumerate(self.agents)},
            {a: bool(terminated[0]) for a in self.agents},
            {a: bool(truncated[0]) for a in self.agents},
            {a: infos[i] for i, a in enumerate(self.agents)},
        )
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out

    def render(self) -> np.ndarray | None:
        """:return: an RGB frame (``rgb_array``), or ``None`` after drawing the window (``human``)"""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = self.make_renderer(self.config, self.render_mode)
        return self._renderer.draw(self.core, 0)

    def close(self) -> None:
        """Close the window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
