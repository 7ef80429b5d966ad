"""
# Smart-warehouse AGV navigation

| Import | `from envs import warehouse_v0` or `pettingzoo.make("parallel", "Warehouse-Small-5-v0")` |
|---|---|
| Agents | `agv_0..N-1` (N = 5 or 10); AGV i drives to target i |
| Action space | `Box(0, 1, (5,))` read as a probability vector `[left, right, up, down, stop]`, or `Discrete(5)` |
| Observation space | `Box(-inf, inf, (2N + 4,))` (14 / 24), plus `obs_rays` range readings |
| Parallel API | yes |

Seed 000 (AGV path planning in a smart warehouse): N AGVs (discs of radius 0.075) and N targets (radius 0.04) on
the floor `[-1, 1]^2` with hard walls, among square shelves: `none`, `small` (2x2 shelves of side 0.40) or `large`
(5x5 shelves of side 0.16), both covering 16 % of the floor (SPEC 1.2 A8). AGVs are MPE particles (SPEC 0.2): force
`((right - left), (up - down)) * 5`, damping 0.25, dt 0.1, soft contact with each other and with the shelves
(centre-to-box distance), no speed cap. AGVs and targets start uniform over free floor.

**Observation** (SPEC 1.3): own velocity, own position, own target offset `g_i - p_i`, the other AGVs' offsets
`p_j - p_i` in index order; with `obs_rays=8` eight range readings (wall, shelf or AGV within 0.5, in [0, 1]).

**Reward** (eq. 1): `r_i = -|p_i - g_i| + 2 * 1[|p_i - g_i| <= r_a + r_g]` (`arrival_bonus="once"`: the +2 only on the
first contact), minus `collision_penalty` per AGV or shelf touched (default 0); `reward_sharing="team"` gives every
AGV `R = sum_i r_i` (eq. 2).

**Termination vs truncation**: never terminated; truncated at `max_cycles` (25). AGVs keep moving after arriving.

**Infos**: `collisions_agv`, `collisions_shelf` (episode so far) and `arrived` (AGVs touching their target now); at
the end of an episode `metrics`: `reward_per_agent`, `reward_team`, `D_ep` (sum over steps of the mean distance to
targets), `final_distance`, `arrival_rate`, `arrived_ever_rate`, `first_arrival_step`, `collisions_agv`,
`collisions_shelf`, `path_length`, `lower_bound_steps` (SPEC 1.6).

**State**: not provided. **Versions**: v0, the paper's task with SPEC 1.2's choices.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from envs.warehouse.policies import REFERENCE_POLICIES
from envs.warehouse.scenario import WarehouseConfig, WarehouseCore

#: Constructor keywords of the task (everything but ``render_mode``).
CONFIG_KEYS = tuple(f.name for f in fields(WarehouseConfig) if f.init)


class WarehouseEnv(ParallelEnv):
    """
    PettingZoo ParallelEnv of one warehouse; every keyword is a ``WarehouseConfig`` field.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``WarehouseConfig`` fields (n_agents, layout, max_cycles, obs_rays, ...)
    """

    metadata = {
        "name": "warehouse_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy straight_line``), see ``policies.py``.
    reference_policies = REFERENCE_POLICIES

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        unknown = sorted(set(kwargs) - set(CONFIG_KEYS))
        if unknown:
            raise TypeError(f"WarehouseEnv got unknown keywords {unknown}; valid: {', '.join(CONFIG_KEYS)}")
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.config = WarehouseConfig(**kwargs)
        self.render_mode = render_mode
        self.core = WarehouseCore(self.config, n_copies=1)
        self.possible_agents = self.config.agents
        self.agents: list[str] = []
        obs_space = self.config.observation_space()
        act_space = self.config.action_space()
        self._observation_spaces = {a: obs_space for a in self.possible_agents}
        self._action_spaces = {a: act_space for a in self.possible_agents}
        self._renderer: Any = None
        self.np_random, _ = seeding.np_random(None)

    @staticmethod
    def make_core(n_copies: int, **kwargs: Any) -> WarehouseCore:
        """
        The batched core behind the native VecEnv (``sb3_marl.make_vec_env`` uses it for this env's ids).

        :param n_copies: number of copies
        :param kwargs: ``WarehouseConfig`` fields
        :return: the core
        """
        return WarehouseCore(WarehouseConfig(**kwargs), n_copies)

    @staticmethod
    def make_renderer(config: WarehouseConfig, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (pygame, imported here)"""
        from envs.warehouse.rendering import WarehouseRenderer

        return WarehouseRenderer(config, render_mode)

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
        :return: observations and (empty) infos
        """
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self.core.reset(np.array([0]), [self.np_random])
        self.agents = list(self.possible_agents)
        if self._renderer is not None:
            self._renderer.reset()
        obs = self.core.observations()[0]
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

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
        info = self.core.copy_infos()[0]
        done = bool(terminated[0] or truncated[0])
        metrics = self.core.metrics(np.array([0]))[0] if done else None
        infos = {}
        for agent in self.agents:
            infos[agent] = dict(info)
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


def parallel_env(**kwargs: Any) -> WarehouseEnv:
    """:return: the ParallelEnv"""
    return WarehouseEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """:return: the AEC version"""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """:return: the AEC version with PettingZoo's order enforcing"""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
