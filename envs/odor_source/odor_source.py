"""
# Odor source localization

| Import | `from envs import odor_source_v0` or `pettingzoo.make("parallel", "OdorSource-Medium-v0")` |
|---|---|
| Agents | `robot_0..n_robots-1` (default one robot) |
| Action space | `Discrete(8)`: move 0.25 m along heading k * 45 degrees, k = 0 is +x (downwind), counter-clockwise |
| Observation space | `Box(-2, 2, (27,))` |
| Parallel API | yes |

Seed 001 (AVW-PPO, Li et al. 2025) as SPEC 2.2-2.3 fills it in: a ventilated room x in [0, 10] m, y in [-3, 3] m, the
inlet at x = 0 blowing U (0.25, 0.5 or 1.0 m/s) along +x, around up to three box obstacles (potential flow), with an
Ornstein-Uhlenbeck meander; a CO source releases 10 puffs per second (Farrell's puff model) under one of three
turbulence levels. The source lies in x in [0.5, 2.5], the robots start in x in [6, 9.5] at least 4 m away; the
plume is warmed up 30 s before the first observation. Every decision is 0.5 s of plume time. A move that would
bring a robot (radius 0.15 m) into a wall or an obstacle is cancelled (a collision). Robots do not collide with
each other.

**Observation**: position `(x/5 - 1, y/3)` (with `observation="egocentric"`: displacement from the start,
`((x - x0)/5, (y - y0)/3)`), `c~ = clip(log10(1 + c)/3, 0, 1)` of the noisy concentration, detection `h = 1[c >= 1]`,
`dc~`, unit anemometer wind, its speed, steps since the last detection / 50 (1 before the first), the upwind
direction at the last detection, the range to walls and obstacles along the 8 headings / 2 m, the previous action
one-hot. `wind_obs=False` zeroes the wind entries 5-7 and 9-10.

**Reward**: `-0.05 + (d_prev - d) / 0.25 - 0.5 collision + 10 success`; with `reward_mode="odor_only"` the distance
term is `0.5 dc~`. The wind-guided term of AVW-PPO is not in the env: the algorithm adds it from the infos.

**Termination vs truncation**: termination when a robot is within 0.5 m of the source; truncation at 300 decisions.

**Infos** (per robot, every step): `wind` (anemometer reading, m/s), `detected`, `distance`, `LB`
(`ceil((d0 - 0.5)/0.25)`), `heading` (rad) and `action` of the last move, `collision`, `concentration`,
`condition`; at the end of an episode `metrics`: `success`, `steps`, `LB`, `efficiency` (`LB / steps`, successes),
`collisions`, `d0`, `search_time`, `condition`.

**State**: not provided. **Versions**: v0, SPEC 2's room.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from envs.odor_source.policies import REFERENCE_POLICIES
from envs.odor_source.scenario import OdorSourceConfig, OdorSourceCore, summarize

#: Constructor keywords of the task (everything but ``render_mode``).
CONFIG_KEYS = tuple(f.name for f in fields(OdorSourceConfig) if f.init)


class OdorSourceEnv(ParallelEnv):
    """
    PettingZoo ParallelEnv of one room; every keyword is an ``OdorSourceConfig`` field.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``OdorSourceConfig`` fields (n_robots, turbulence, wind_speed, obstacles, mixed, reward_mode, ...)
    """

    metadata = {
        "name": "odor_source_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy surge_cast``), see ``policies.py``.
    reference_policies = REFERENCE_POLICIES

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        unknown = sorted(set(kwargs) - set(CONFIG_KEYS))
        if unknown:
            raise TypeError(f"OdorSourceEnv got unknown keywords {unknown}; valid: {', '.join(CONFIG_KEYS)}")
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.config = OdorSourceConfig(**kwargs)
        self.render_mode = render_mode
        self.core = OdorSourceCore(self.config, n_copies=1)
        self.possible_agents = self.config.agents
        self.agents: list[str] = []
        obs_space = self.config.observation_space()
        act_space = self.config.action_space()
        self._observation_spaces = {a: obs_space for a in self.possible_agents}
        self._action_spaces = {a: act_space for a in self.possible_agents}
        self._renderer: Any = None
        self.np_random, _ = seeding.np_random(None)

    @staticmethod
    def make_core(n_copies: int, **kwargs: Any) -> OdorSourceCore:
        """
        The batched core behind the native VecEnv (``sb3_marl.make_vec_env`` uses it for this env's ids).

        :param n_copies: number of copies
        :param kwargs: ``OdorSourceConfig`` fields
        :return: the core
        """
        return OdorSourceCore(OdorSourceConfig(**kwargs), n_copies)

    @staticmethod
    def make_renderer(config: OdorSourceConfig, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (matplotlib, imported here)"""
        from envs.odor_source.rendering import OdorSourceRenderer

        return OdorSourceRenderer(config, render_mode)

    @staticmethod
    def summarize_metrics(metrics: list[dict[str, Any]]) -> dict[str, Any]:
        """:return: SR, ASS, ASS_all, efficiency, collisions, episodes over episode ``metrics`` (SPEC 2.6)"""
        return summarize(metrics)

    def observation_space(self, agent: str) -> spaces.Space:
        """:return: the agent's observation space"""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """:return: the agent's action space"""
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        """
        :param seed: seed of this env's generator (``None``: continue it)
        :param options: unused
        :return: observations and infos (the first readings)
        """
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self.core.reset(np.array([0]), [self.np_random])
        self.agents = list(self.possible_agents)
        if self._renderer is not None:
            self._renderer.reset()
        obs = self.core.observations()[0]
        infos = self.core.agent_infos()[0]
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: infos[i] for i, a in enumerate(self.agents)}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """
        :param actions: one heading per robot
        :return: PettingZoo's parallel step tuple
        """
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        stacked = np.array([int(actions[a]) for a in self.agents])[None]
        rewards, terminated, truncated = self.core.step(stacked)
        obs = self.core.observations()[0]
        per_robot = self.core.agent_infos()[0]
        done = bool(terminated[0] or truncated[0])
        metrics = self.core.metrics(np.array([0]))[0] if done else None
        infos = {}
        for i, agent in enumerate(self.agents):
            infos[agent] = per_robot[i]
            if metrics is not None:
                infos[agent]["metrics"] = metrics
        out = (
            {a: obs[i] for i, a in enumerate(self.agents)},
            {a: float(rewards[0, i]) for i, a in enumerate(self.agents)},
            {a: bool(terminated[0]) for a in self.agents},
            {a: bool(truncated[0]) for a in self.agents},
            infos,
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


def parallel_env(**kwargs: Any) -> OdorSourceEnv:
    """:return: the ParallelEnv"""
    return OdorSourceEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """:return: the AEC version"""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """:return: the AEC version with PettingZoo's order enforcing"""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
