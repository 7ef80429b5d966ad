"""
The contract every multi-agent VecEnv of the package keeps, whatever steps the copies (SuperSuit or a batched core).

- slot ``i = copy * n_agents + agent``, described by ``layout`` (an ``AgentLayout``);
- ``seed(s)``: copy ``k`` resets with ``s + k`` at the next ``reset()``;
- bool dones; on every done slot ``info["TimeLimit.truncated"] = truncated and not terminated`` and
  ``info["terminal_observation"]``;
- ``infos[copy * n_agents]["episode"]`` once per finished copy episode: ``r`` (mean over the copy's agents of their
  return), ``r_sum``, ``r_agents``, ``l``, ``t``, ``copy`` and the env's ``metrics``; optional ``monitor.csv``, whose
  ``l`` counts the episode's agent-steps (``n_agents * steps``: what it adds to ``num_timesteps``, so that
  ``rl_zoo3.plots.plot_train``'s cumulative sum of ``l`` is the run's agent-steps) and ``steps`` the copy's steps;
- ``alive_mask`` (agents that left the game), action masks for ``MaskablePPO``, idempotent ``close()``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from sb3_marl.vec_env.errors import ClosedVecEnvError
from sb3_marl.vec_env.layout import AgentLayout

StepReturn = tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]


class MultiAgentVecEnv(VecEnv):
    """
    Shared bookkeeping of the multi-agent VecEnvs; subclasses step the copies.

    :param layout: slots of the VecEnv
    :param observation_space: per-agent observation space
    :param action_space: per-agent action space
    :param render_mode: render mode of the copies
    :param monitor_dir: folder for a ``monitor.csv`` with one row per copy episode (``None``: no file)
    :param env_id: name recorded in the monitor file and in saved zips
    :param track_alive: read ``info["alive"]`` into ``alive_mask``
    """

    def __init__(
        self,
        layout: AgentLayout,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        render_mode: str | None,
        monitor_dir: str | None,
        env_id: str,
        track_alive: bool = False,
    ) -> None:
        self.layout = layout
        self._render_mode = render_mode
        self.closed = False
        super().__init__(layout.num_envs, observation_space, action_space)
        n = layout.num_envs
        self.alive_mask = np.ones(n, dtype=bool)
        self._track_alive = track_alive
        self._masks: list[np.ndarray] | None = None
        self._ep_returns = np.zeros(n, dtype=np.float64)
        self._ep_lengths = np.zeros(layout.n_copies, dtype=np.int64)
        self._t_start = time.time()
        self.episode_counts = np.zeros(layout.n_copies, dtype=np.int64)
        self._writer = (
            ResultsWriter(
                f"{monitor_dir}/monitor.csv", header={"t_start": self._t_start, "env_id": env_id}, extra_keys=("steps",)
            )
            if monitor_dir is not None
            else None
        )
        #: env id, env kwargs and VecEnv options, recorded in saved zips (filled by ``make_vec_env``)
        self.scenario: dict[str, Any] = {"env_id": env_id or None, "env_kwargs": {}, "vec_env_kwargs": {}}
        self._base_seed: int | None = None

    # ------------------------------------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """
        Seed every copy at the next ``reset()``: copy ``k`` gets ``seed + k`` (SB3's VecEnv convention).

        :param seed: base seed (``None``: a random one)
        :return: the seed of each slot (the seed of its copy)
        """
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))
        self._base_seed = int(seed)
        return [self._base_seed + k for k in range(self.layout.n_copies) for _ in range(self.layout.n_agents)]

    def reset(self) -> np.ndarray:
        """:return: first observations of every slot (subclasses)"""
        raise NotImplementedError

    def _take_seed(self) -> int | None:
        seed, self._base_seed = self._base_seed, None
        return seed

    def _after_reset(self, infos: list[dict[str, Any]]) -> None:
        self.reset_infos = infos
        self._reset_options()
        self._ep_returns[:] = 0.0
        self._ep_lengths[:] = 0
        self.alive_mask[:] = True
        self._update_masks(infos)

    # ---------------------------------------------------------------------------------------------- step
    def step(self, actions: np.ndarray) -> StepReturn:
        """
        :param actions: one action per slot
        :return: observations, rewards, bool dones and infos of every slot (auto-reset per copy)
        """
        self.step_async(actions)
        return self.step_wait()

    def step_wait(self) -> StepReturn:
        """:return: observations, rewards, bool dones and infos of every slot (subclasses)"""
        raise NotImplementedError

    def _postprocess(
        self,
        rewards: np.ndarray,
        terms: np.ndarray,
        truncs: np.ndarray,
        infos: list[dict[str, Any]],
        fresh_done_infos: bool = False,
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """
        Bool dones, ``TimeLimit.truncated``, episode statistics, alive and action masks (``infos`` is modified).

        :param fresh_done_infos: the backend built a new dict for every done slot (else they are copied first)
        """
        terms = np.asarray(terms, dtype=bool)
        truncs = np.asarray(truncs, dtype=bool)
        dones = terms | truncs
        self._ep_returns += rewards
        self._ep_lengths += 1
        if self._track_alive:
            for i, info in enumerate(infos):
                if info.get("alive") is False:
                    self.alive_mask[i] = False
        if dones.any():
            time_limit = (truncs & ~terms).tolist()
            for slot in np.flatnonzero(dones).tolist():
                info = infos[slot] if fresh_done_infos else dict(infos[slot])  # backends may share dicts between slots
                info["TimeLimit.truncated"] = time_limit[slot]
                infos[slot] = info
            finished = np.flatnonzero(self.layout.reshape(dones).all(axis=1))
            if len(finished):
                self._finish_episodes(finished, infos)
        if self._masks is not None:
            self._update_masks(infos)
        return dones, infos

    def _finish_episodes(self, copies: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Write ``infos[copy * n_agents]["episode"]`` for every copy whose episode just ended, and reset its sums."""
        n = self.layout.n_agents
        returns = self._ep_returns.reshape(-1, n)[copies]
        elapsed = round(time.time() - self._t_start, 6)
        rows = zip(
            copies.tolist(),
            returns.mean(axis=1).round(6).tolist(),
            returns.sum(axis=1).round(6).tolist(),
            returns.round(6).tolist(),
            self._ep_lengths[copies].tolist(),
            strict=True,
        )
        for copy, mean, total, per_agent, length in rows:
            episode: dict[str, Any] = {
                "r": mean,
                "r_sum": total,
                "r_agents": per_agent,
                "l": length,
                "t": elapsed,
                "copy": copy,
            }
            first = copy * n
            for info in infos[first : first + n]:
                metrics = info.get("metrics")
                if isinstance(metrics, dict):
                    episode["metrics"] = dict(metrics)
                    break
            infos[first]["episode"] = episode
            if self._writer is not None:
                self._writer.write_row({"r": mean, "l": length * n, "t": elapsed, "steps": length})
        slots = self.layout.reshape(np.arange(self.num_envs))[copies].ravel()
        self._ep_returns[slots] = 0.0
        self._ep_lengths[copies] = 0
        self.alive_mask[slots] = True
        self.episode_counts[copies] += 1

    # ------------------------------------------------------------------------------------- action masks
    def _update_masks(self, infos: list[dict[str, Any]]) -> None:
        if not any("action_mask" in info for info in infos):
            return
        masks = self._masks if self._masks is not None else self._default_masks()
        for i, info in enumerate(infos):
            if "action_mask" in info:
                masks[i] = np.asarray(info["action_mask"], dtype=bool)
        self._masks = masks

    def _default_masks(self) -> list[np.ndarray]:
        if not isinstance(self.action_space, spaces.Discrete):
            raise TypeError(f"action masks need a Discrete action space, this env has {self.action_space}")
        return [np.ones(int(self.action_space.n), dtype=bool) for _ in range(self.num_envs)]

    def action_masks(self) -> list[np.ndarray]:
        """:return: the action mask of every slot, from ``info["action_mask"]`` (all ones where the env gives none)"""
        if self._masks is None:
            return self._default_masks()
        return list(self._masks)

    # -------------------------------------------------------------------------------- attribute access
    def _copy_envs(self, indices: VecEnvIndices) -> list[Any]:
        """:return: the object answering ``get_attr`` / ``env_method`` for each slot (subclasses)"""
        raise NotImplementedError(f"{type(self).__name__} gives no access to its copies' attributes")

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """:return: the attribute of the copy of each slot"""
        count = len(list(self._get_indices(indices)))
        if attr_name == "render_mode":
            return [self._render_mode] * count
        if attr_name == "action_masks":
            return [self.action_masks] * count
        return [getattr(env, attr_name) for env in self._copy_envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the copy of each slot."""
        for env in self._copy_envs(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """
        Call a method of the copy of each slot; ``"action_masks"`` returns each slot's own mask
        (what sb3-contrib's MaskablePPO asks for).
        """
        if method_name == "action_masks":
            masks = self.action_masks()
            return [masks[i] for i in self._get_indices(indices)]
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._copy_envs(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """:return: False for each slot (PettingZoo copies are not gymnasium-wrapped)"""
        return [False for _ in self._get_indices(indices)]

    # ---------------------------------------------------------------------------------------------- close
    def _close_backend(self) -> None:
        """Release what steps the copies (subclasses)."""

    def close(self) -> None:
        """Close every copy and stop worker processes; safe to call twice."""
        if self.closed:
            return
        self.closed = True
        self._close_backend()
        if self._writer is not None:
            self._writer.close()

    def _check_open(self) -> None:
        if self.closed:
            raise ClosedVecEnvError("this VecEnv was closed; build a new one with sb3_marl.make_vec_env")

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return indices
