"""
Per-copy PettingZoo wrapper that gives every agent one fixed VecEnv slot.

It replaces three SuperSuit wrappers with one numpy pass per step:

- ``pad_observations_v0`` + ``agent_indicator_v0`` (per-agent lambda wrappers that halve throughput):
  observations are zero-padded to the largest agent's size and optionally followed by a one-hot agent
  (or team) indicator, written into one preallocated array per step;
- ``black_death_v3``, which reports no termination for an agent that leaves, turns truncation into
  termination and drops infos: here the step where an agent leaves reports its real reward,
  ``terminated``/``truncated`` as the env gave them and its real last observation as
  ``info["terminal_observation"]``; afterwards the slot gets zero observations, zero reward and
  ``info["alive"] = False`` until the copy resets, and the underlying env is never stepped for it;
- per-copy seeding: the VecEnv passes one base seed through ``options`` and copy ``k`` resets with
  ``base + k`` (SuperSuit's multi-process path gives copies duplicate seeds).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_marl.vec_env.errors import AgentDeathError, IncompatibleAgentSpaces
from sb3_marl.vec_env.layout import team_of

SEED_OPTION = "sb3_marl_seed"
AgentIndicator = Literal["id", "type"] | None
AgentDeath = Literal["error", "mask"]


def _describe_spaces(env: ParallelEnv, kind: str) -> str:
    getter = env.observation_space if kind == "observation" else env.action_space
    return "; ".join(f"{agent}: {getter(agent)}" for agent in env.possible_agents)


class AgentSlotsWrapper(ParallelEnv):
    """
    :param env: the PettingZoo ParallelEnv (one copy)
    :param copy_index: index of this copy in the VecEnv (its seed offset)
    :param pad_observations: zero-pad observations of agents with smaller Box spaces
    :param agent_indicator: append a one-hot of the agent index (``"id"``) or of its team (``"type"``)
    :param agent_death: ``"error"`` if an agent leaving early is a bug, ``"mask"`` to keep its slot (dead)
    """

    def __init__(
        self,
        env: ParallelEnv,
        copy_index: int = 0,
        pad_observations: bool = False,
        agent_indicator: AgentIndicator = None,
        agent_death: AgentDeath = "error",
    ) -> None:
        if agent_indicator not in (None, "id", "type"):
            raise ValueError(f"agent_indicator must be None, 'id' or 'type', got {agent_indicator!r}")
        if agent_death not in ("error", "mask"):
            raise ValueError(f"agent_death must be 'error' or 'mask', got {agent_death!r}")
        self.env = env
        self.copy_index = copy_index
        self.agent_death = agent_death
        self.possible_agents = list(env.possible_agents)
        self.agents = list(self.possible_agents)
        self.metadata = getattr(env, "metadata", {})
        self._n = len(self.possible_agents)
        self._action_space = self._common_action_space()
        self._obs_space, self._obs_sizes, self._indicators = self._build_observation_space(pad_observations, agent_indicator)
        self._transform = pad_observations or agent_indicator is not None
        self._zero_obs = np.zeros(self._obs_space.shape, dtype=self._obs_space.dtype)

    # ----------------------------------------------------------------------------------------------- spaces
    def _common_action_space(self) -> spaces.Space:
        first = self.env.action_space(self.possible_agents[0])
        if any(self.env.action_space(a) != first for a in self.possible_agents):
            raise IncompatibleAgentSpaces(
                "parameter sharing needs one action space for all agents, got "
                f"{_describe_spaces(self.env, 'action')}. Train the teams with separate models, or give the agents "
                "a common action space in the env."
            )
        return first

    def _build_observation_space(
        self, pad: bool, indicator: AgentIndicator
    ) -> tuple[spaces.Box, list[int], np.ndarray | None]:
        obs_spaces = [self.env.observation_space(a) for a in self.possible_agents]
        same = all(s == obs_spaces[0] for s in obs_spaces)
        if not same and not pad:
            raise IncompatibleAgentSpaces(
                f"the agents' observation spaces differ ({_describe_spaces(self.env, 'observation')}). "
                "Pass pad_observations=True (YAML: `pad_observations: true`) to zero-pad them, best with "
                "agent_indicator='type' (YAML: `agent_indicator: type`) so the shared policy knows which role it plays."
            )
        if not (pad or indicator):
            return obs_spaces[0], [], None
        if not all(isinstance(s, spaces.Box) and len(s.shape) == 1 for s in obs_spaces):
            raise IncompatibleAgentSpaces(
                f"padding and agent indicators need flat Box observations, got {_describe_spaces(self.env, 'observation')}"
            )
        sizes = [int(s.shape[0]) for s in obs_spaces]
        width = max(sizes)
        dtype = np.result_type(*[s.dtype for s in obs_spaces])
        low = np.zeros(width, dtype=np.float64)
        high = np.zeros(width, dtype=np.float64)
        for s, n in zip(obs_spaces, sizes, strict=True):
            low[:n] = np.minimum(low[:n], s.low)
            high[:n] = np.maximum(high[:n], s.high)
        indicators = None
        if indicator is not None:
            labels = self.possible_agents if indicator == "id" else [team_of(a) for a in self.possible_agents]
            kinds = list(dict.fromkeys(labels))
            indicators = np.zeros((self._n, len(kinds)), dtype=dtype)
            for i, label in enumerate(labels):
                indicators[i, kinds.index(label)] = 1
            low = np.concatenate([low, np.zeros(len(kinds))])
            high = np.concatenate([high, np.ones(len(kinds))])
        return spaces.Box(low=low.astype(dtype), high=high.astype(dtype), dtype=dtype), sizes, indicators

    def observation_space(self, agent: str) -> spaces.Space:
        """:return: the common (padded) observation space"""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        """:return: the common action space"""
        return self._action_space

    # ------------------------------------------------------------------------------------------ transform
    def _observations(self, obs: dict[str, Any]) -> dict[str, Any]:
        if not self._transform and len(obs) == self._n:
            return obs
        if not self._transform:
            return {a: obs[a] if a in obs else self._zero_obs for a in self.possible_agents}
        # One fresh array per step: its rows may be kept as terminal observations.
        out = np.zeros((self._n, *self._obs_space.shape), dtype=self._obs_space.dtype)
        if self._indicators is not None:
            out[:, out.shape[1] - self._indicators.shape[1] :] = self._indicators
        for i, agent in enumerate(self.possible_agents):
            value = obs.get(agent)
            if value is not None:
                out[i, : self._obs_sizes[i]] = value
        return {agent: out[i] for i, agent in enumerate(self.possible_agents)}

    # --------------------------------------------------------------------------------------------- API
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        """
        :param seed: seed for this copy (used as is)
        :param options: reset options; the key ``sb3_marl_seed`` (a base seed) is consumed: copy ``k`` uses base + k
        :return: observations and infos of every agent
        """
        if options and SEED_OPTION in options:
            options = dict(options)
            base = options.pop(SEED_OPTION)
            if base is not None:
                seed = int(base) + self.copy_index
        obs, infos = self.env.reset(seed=seed, options=options or None)
        self.agents = list(self.possible_agents)
        return self._observations(obs), {a: infos.get(a, {}) for a in self.possible_agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """
        :param actions: one action per slot (actions of dead agents are dropped)
        :return: PettingZoo parallel step tuple covering every agent of ``possible_agents``
        """
        live = self.env.agents
        if len(live) != self._n:
            actions = {a: actions[a] for a in live}
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        remaining = len(self.env.agents)
        if remaining == self._n or (remaining == 0 and len(obs) == self._n):
            if remaining == 0:
                self.agents = []
            return self._observations(obs), rewards, terms, truncs, infos
        return self._step_with_departures(obs, rewards, terms, truncs, infos, remaining == 0)

    def _step_with_departures(
        self, obs: dict, rewards: dict, terms: dict, truncs: dict, infos: dict, env_over: bool
    ) -> tuple[dict, dict, dict, dict, dict]:
        if self.agent_death == "error":
            gone = [a for a in self.possible_agents if a not in self.env.agents]
            raise AgentDeathError(
                f"agents {gone} left the game of copy {self.copy_index} before the episode ended. Pass "
                "agent_death='mask' (YAML: `agent_death: mask`, SuperSuit's black_death) to keep their slots, "
                "reported dead through info['alive'] and VecEnv.alive_mask."
            )
        out_obs = self._observations(obs)
        out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}
        for agent in self.possible_agents:
            if agent in obs:
                out_rew[agent] = rewards.get(agent, 0.0)
                out_term[agent] = bool(terms.get(agent, False))
                out_trunc[agent] = bool(truncs.get(agent, False))
                info = dict(infos.get(agent, {}))
                if not env_over and (out_term[agent] or out_trunc[agent]):
                    info["terminal_observation"] = out_obs[agent]
                    info["alive"] = False
                    out_obs[agent] = self._zero_obs.copy()
                out_info[agent] = info
            else:  # left the game at an earlier step
                out_rew[agent] = 0.0
                out_term[agent] = env_over
                out_trunc[agent] = False
                out_info[agent] = {"alive": False}
        self.agents = [] if env_over else list(self.possible_agents)
        return out_obs, out_rew, out_term, out_trunc, out_info

    def action_masks(self) -> list[np.ndarray | None]:
        """:return: the env's action mask for each agent, or ``None`` where the env has none"""
        getter = getattr(self.env.unwrapped, "action_mask", None)
        return [getter(a) if callable(getter) else None for a in self.possible_agents]

    def render(self) -> Any:
        """:return: the env's rendering"""
        return self.env.render()

    def close(self) -> None:
        """Close the env."""
        self.env.close()

    def state(self) -> np.ndarray:
        """:return: the env's global state"""
        return self.env.state()

    @property
    def unwrapped(self) -> ParallelEnv:
        """The innermost env."""
        return self.env.unwrapped

    @property
    def render_mode(self) -> str | None:
        """The env's render mode."""
        return getattr(self.env, "render_mode", None)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.env, name)
