"""Small PettingZoo envs that make each VecEnv contract case happen on purpose."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class ToyEnv(ParallelEnv):
    """
    Agents observe noise drawn from the seeded RNG plus the step counter; reward = 1 per live agent per step.

    :param n_agents: number of agents
    :param max_cycles: truncation step
    :param terminate_at: step at which every agent terminates (``None``: never), checked before truncation
    :param leave_at: ``{agent: step}`` at which that agent terminates and leaves the game
    :param nan_at: step whose reward of agent 1 is NaN
    :param masked_action: action index forbidden through ``info["action_mask"]`` (``None``: no masks)
    :param obs_sizes: per-agent observation sizes (heterogeneous spaces)
    """

    metadata = {"name": "toy_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}  # noqa: RUF012 (PettingZoo API)

    def __init__(
        self,
        n_agents: int = 2,
        max_cycles: int = 5,
        terminate_at: int | None = None,
        leave_at: dict[str, int] | None = None,
        nan_at: int | None = None,
        masked_action: int | None = None,
        obs_sizes: list[int] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        sizes = obs_sizes or [3] * n_agents
        self._obs_spaces = {
            a: spaces.Box(-np.inf, np.inf, (n,), np.float32) for a, n in zip(self.possible_agents, sizes, strict=True)
        }
        self._act_spaces = {a: spaces.Discrete(3) for a in self.possible_agents}
        self.max_cycles = max_cycles
        self.terminate_at = terminate_at
        self.leave_at = leave_at or {}
        self.nan_at = nan_at
        self.masked_action = masked_action
        self.render_mode = render_mode
        self.t = 0
        self.steps_taken = 0
        self.actions_seen: list[dict[str, Any]] = []

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    def _obs(self, agent: str) -> np.ndarray:
        n = self._obs_spaces[agent].shape[0]
        out = self.np_random.normal(size=n).astype(np.float32)
        out[0] = self.t
        return out

    def _info(self) -> dict[str, Any]:
        if self.masked_action is None:
            return {}
        mask = np.ones(3, dtype=np.int8)
        mask[self.masked_action] = 0
        return {"action_mask": mask}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        if seed is not None or not hasattr(self, "np_random"):
            self.np_random = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.t = 0
        return {a: self._obs(a) for a in self.agents}, {a: self._info() for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        self.t += 1
        self.steps_taken += 1
        self.actions_seen.append(dict(actions))
        obs = {a: self._obs(a) for a in self.agents}
        rewards = {a: 1.0 for a in self.agents}
        if self.nan_at == self.t and len(self.agents) > 1:
            rewards[self.agents[1]] = float("nan")
        ended = self.terminate_at is not None and self.t >= self.terminate_at
        terms = {a: ended or self.leave_at.get(a) == self.t for a in self.agents}
        truncs = {a: not terms[a] and self.t >= self.max_cycles for a in self.agents}
        infos = {a: self._info() for a in self.agents}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def render(self) -> np.ndarray:
        return np.full((8, 8, 3), self.t, dtype=np.uint8)
