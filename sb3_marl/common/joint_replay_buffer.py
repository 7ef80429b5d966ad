"""
Replay buffer that samples whole env copies: every agent's transition of one copy at one step.

SB3's ``ReplayBuffer`` already stores a step of every VecEnv slot side by side (``(buffer_size, n_envs, ...)``); with
slot ``i = copy * n_agents + agent`` the slots of one copy are contiguous, so a joint sample is one time index and
one copy. Centralized critics (MADDPG) and value decomposition (VDN) learn from these joint samples. ``sample``
(single slots) keeps working for code that expects SB3's buffer.

With ``n_opponents = K > 0`` (a team's view of a two-team env, ``sb3_marl.vec_env.team_vec_env``) the buffer also keeps,
per step and copy, the other team's observations, actions and next observations, read from the infos of the copy's
first slot (``opponent_obs``, ``opponent_actions``, ``opponent_next_obs``), so that a centralized critic sees both teams
(seed 002, SPEC B12).

With ``track_active=True`` it also keeps, per step and copy, which agents were active when they acted: the
``agent_active`` flags of the copy's first-slot info at the step before (all True at an episode's first step, and
when an env gives none), so that a learner can leave out agents whose actions no longer matter (a captured attacker
of the defense game); the step where an agent becomes inactive (its capture) still counts, its action moved it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_marl.common.info_keys import AGENT_ACTIVE_KEY


class JointSamples(NamedTuple):
    """
    A batch of joint transitions; ``B`` copies-steps, ``N`` agents.

    :param observations: ``(B, N, *obs_shape)``
    :param actions: ``(B, N, *action_shape)``
    :param next_observations: ``(B, N, *obs_shape)``
    :param dones: ``(B, N)`` terminal flags (time-outs excluded, so they bootstrap)
    :param rewards: ``(B, N)``
    :param opponent_observations: ``(B, K, *obs_shape)`` the other team's observations (``None`` without opponents)
    :param opponent_actions: ``(B, K, *action_shape)`` the other team's actions
    :param opponent_next_observations: ``(B, K, *obs_shape)`` the other team's next observations
    :param active: ``(B, N)`` 1 for the agents that were active at the step, 0 for the others (``None`` unless the
        buffer tracks them)
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    opponent_observations: th.Tensor | None = None
    opponent_actions: th.Tensor | None = None
    opponent_next_observations: th.Tensor | None = None
    active: th.Tensor | None = None


class JointReplayBuffer(ReplayBuffer):
    """
    :param buffer_size: transitions kept (over all slots, as SB3 counts)
    :param observation_space: per-agent observation space
    :param action_space: per-agent action space
    :param device: torch device
    :param n_envs: VecEnv slots (copies x agents)
    :param n_agents: agents per copy
    :param optimize_memory_usage: SB3's option (next observations read from the following step)
    :param handle_timeout_termination: keep time-outs apart from terminations (SB3's default)
    :param n_opponents: agents of the other team per copy whose observations and actions are stored too (0: none)
    :param track_active: also store each agent's ``agent_active`` flag per step (:attr:`JointSamples.active`)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        n_agents: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_opponents: int = 0,
        track_active: bool = False,
    ) -> None:
        if n_opponents and optimize_memory_usage:
            raise ValueError("JointReplayBuffer: n_opponents > 0 does not support optimize_memory_usage=True")
        if n_agents < 1 or n_envs % n_agents:
            raise ValueError(f"JointReplayBuffer: n_envs ({n_envs}) must be a multiple of n_agents ({n_agents})")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.n_agents = n_agents
        self.n_copies = n_envs // n_agents
        self.n_opponents = int(n_opponents)
        if self.n_opponents:
            rows, k = self.buffer_size, self.n_opponents
            self.opponent_observations = np.zeros((rows, self.n_copies, k, *self.obs_shape), dtype=observation_space.dtype)
            self.opponent_next_observations = np.zeros_like(self.opponent_observations)
            self.opponent_actions = np.zeros(
                (rows, self.n_copies, k, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype)
            )
        self.track_active = bool(track_active)
        if self.track_active:
            self.agent_active = np.ones((self.buffer_size, self.n_copies, n_agents), dtype=bool)
            #: the flags after the last step added: which agents act at the next one
            self.active_before = np.ones((self.n_copies, n_agents), dtype=bool)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's ``add``; with opponents, also the other team's part of the step from the copies' first-slot infos (and
        the agents' ``agent_active`` flags when tracked)."""
        if self.track_active:
            self.agent_active[self.pos] = self.active_before
            ended = np.asarray(np.asarray(done).reshape(self.n_copies, self.n_agents).any(axis=1))
            for copy in range(self.n_copies):
                flags = infos[copy * self.n_agents].get(AGENT_ACTIVE_KEY)
                after = bool(ended[copy]) or flags is None  # a new episode starts with every agent active
                self.active_before[copy] = True if after else np.asarray(flags, dtype=bool)
        if self.n_opponents:
            k = self.n_opponents
            for copy in range(self.n_copies):
                info = infos[copy * self.n_agents]
                if "opponent_obs" not in info:
                    raise KeyError(
                        "JointReplayBuffer(n_opponents>0) needs infos with opponent_obs / opponent_actions / "
                        "opponent_next_obs (a TeamVecEnv from sb3_marl.vec_env.team_vec_env)"
                    )
                self.opponent_observations[self.pos, copy] = np.asarray(info["opponent_obs"]).reshape(k, *self.obs_shape)
                self.opponent_next_observations[self.pos, copy] = np.asarray(info["opponent_next_obs"]).reshape(
                    k, *self.obs_shape
                )
                self.opponent_actions[self.pos, copy] = np.asarray(info["opponent_actions"]).reshape(k, self.action_dim)
        super().add(obs, next_obs, action, reward, done, infos)

    def sample_joint(self, batch_size: int, env: VecNormalize | None = None) -> JointSamples:
        """
        :param batch_size: number of (step, copy) pairs
        :param env: VecNormalize to normalize with, if any
        :return: joint transitions
        """
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise RuntimeError("the replay buffer is empty: collect transitions before sampling")
        if self.optimize_memory_usage and self.full:
            steps = (np.random.randint(1, self.buffer_size, size=batch_size) + self.pos) % self.buffer_size
        else:
            steps = np.random.randint(0, upper, size=batch_size)
        copies = np.random.randint(0, self.n_copies, size=batch_size)

        def rows_of(array: np.ndarray, at: np.ndarray = steps) -> np.ndarray:
            # the N slots of a copy are contiguous: one block per sample, (B, N, ...); np.take of whole blocks is
            # several times faster than a fancy index over two axes, with the same result
            blocks = array.reshape(array.shape[0] * self.n_copies, self.n_agents, *array.shape[2:])
            return np.take(blocks, at * self.n_copies + copies, axis=0)

        obs = rows_of(self.observations)
        if self.optimize_memory_usage:
            next_obs = rows_of(self.observations, (steps + 1) % self.buffer_size)
        else:
            next_obs = rows_of(self.next_observations)
        dones = rows_of(self.dones) * (1 - rows_of(self.timeouts))
        data: tuple[Any, ...] = (
            self._normalize_obs(obs, env),
            rows_of(self.actions),
            self._normalize_obs(next_obs, env),
            dones,
            self._normalize_reward(rows_of(self.rewards), env),
        )
        parts: dict[str, Any] = {}
        if self.n_opponents:
            parts["opponent_observations"] = self._normalize_obs(self.opponent_observations[steps, copies], env)
            parts["opponent_actions"] = self.opponent_actions[steps, copies]
            parts["opponent_next_observations"] = self._normalize_obs(self.opponent_next_observations[steps, copies], env)
        if self.track_active:
            parts["active"] = self.agent_active[steps, copies].astype(np.float32)
        # every array here is a fresh copy (fancy indexing), so the tensors can share its memory
        extra = {name: self.to_torch(value, copy=False) for name, value in parts.items()}
        return JointSamples(*(self.to_torch(value, copy=False) for value in data), **extra)
