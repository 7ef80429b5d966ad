"""
SB3 VecEnv over SuperSuit's converters (``pettingzoo_env_to_vec_env_v1`` + SuperSuit's concatenation of copies).

What it fixes of SuperSuit 3.11's own SB3 wrapper (``concat_vec_envs_v1(..., base_class="stable_baselines3")``):

- ``seed()`` crashed (``'ConcatVecEnv' object has no attribute 'seed'``): the seed is stored and applied at the next
  ``reset()``, copy ``k`` getting ``seed + k`` also with worker processes (SuperSuit gives duplicates there);
- ``infos[i]["TimeLimit.truncated"]`` was never set, so SB3 never bootstrapped at ``max_cycles``: it is set to
  ``truncated and not terminated`` on every done slot, as SB3's own VecEnvs do;
- dones were uint8: they are bool;
- worker processes hung (10 s per ``close()``, forever at interpreter exit): they are told to terminate and joined;
- episode statistics: ``infos[copy * n_agents]["episode"]`` holds one entry per finished copy episode (not per
  agent), with the mean and sum over agents of their returns, the length, and the env's own ``metrics``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
from supersuit.vector import MakeCPUAsyncConstructor, MarkovVectorEnv
from supersuit.vector.multiproc_vec import ProcConcatVec

from sb3_marl.vec_env.agent_slots_wrapper import SEED_OPTION, AgentSlotsWrapper
from sb3_marl.vec_env.errors import ClosedVecEnvError
from sb3_marl.vec_env.layout import AgentLayout

#: Attributes answered by the VecEnv itself, also with worker processes.
_LOCAL_ATTRS = ("render_mode", "action_masks")


class _CopyFactory:
    """Picklable zero-argument factory of one wrapped copy (SuperSuit runs it inside its worker processes)."""

    def __init__(self, env_fn: Callable[[], ParallelEnv], copy_index: int, wrapper_kwargs: dict[str, Any]) -> None:
        self.env_fn = env_fn
        self.copy_index = copy_index
        self.wrapper_kwargs = wrapper_kwargs

    def __call__(self) -> MarkovVectorEnv:
        env = AgentSlotsWrapper(self.env_fn(), copy_index=self.copy_index, **self.wrapper_kwargs)
        return MarkovVectorEnv(env)


def _shutdown(venv: Any) -> None:
    """Stop SuperSuit worker processes without its 10 s join per worker (they never leave their loop on "close")."""
    if isinstance(venv, ProcConcatVec):
        for pipe, proc in zip(venv.pipes, venv.procs, strict=True):
            try:
                if proc.is_alive():
                    pipe.send(("close", None))
                    if pipe.poll(5):
                        pipe.recv()
                    pipe.send("terminate")
            except (OSError, EOFError, BrokenPipeError):
                pass
        deadline = time.monotonic() + 5
        for proc in venv.procs:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1)
        for pipe in venv.pipes:
            pipe.close()
        venv.pipes, venv.procs = [], []
    else:
        venv.close()


class SuperSuitVecEnv(VecEnv):
    """
    Multi-agent SB3 VecEnv: one slot per agent of each copy, slot ``i = copy * n_agents + agent``.

    :param env_fn: zero-argument factory of the PettingZoo ParallelEnv
    :param n_copies: number of env copies
    :param num_cpus: worker processes (0 or 1: all copies in this process)
    :param pad_observations: zero-pad heterogeneous Box observations (in numpy, see ``AgentSlotsWrapper``)
    :param agent_indicator: ``None``, ``"id"`` or ``"type"``: append a one-hot of the agent or of its team
    :param agent_death: ``"error"`` or ``"mask"`` for envs whose agents leave before the episode ends
    :param learners: agent or team names controlled by learning models (``None``: all)
    :param monitor_dir: folder for a ``monitor.csv`` with one row per copy episode (``None``: no file)
    :param env_id: name recorded in the monitor file
    """

    def __init__(
        self,
        env_fn: Callable[[], ParallelEnv],
        n_copies: int = 1,
        num_cpus: int = 0,
        pad_observations: bool = False,
        agent_indicator: str | None = None,
        agent_death: str = "error",
        learners: Iterable[str] | None = None,
        monitor_dir: str | None = None,
        env_id: str = "",
    ) -> None:
        if n_copies < 1:
            raise ValueError(f"n_copies (the number of env copies, rl-zoo's n_envs) must be >= 1, got {n_copies}")
        wrapper_kwargs = {"pad_observations": pad_observations, "agent_indicator": agent_indicator, "agent_death": agent_death}
        probe = _CopyFactory(env_fn, 0, wrapper_kwargs)()
        agents = list(probe.par_env.possible_agents)
        self._render_mode = probe.render_mode
        observation_space, action_space = probe.observation_space, probe.action_space
        probe.close()
        self.layout = AgentLayout.from_agents(n_copies, agents, learners)
        factories = [_CopyFactory(env_fn, k, wrapper_kwargs) for k in range(n_copies)]
        num_cpus = min(num_cpus, n_copies)
        self.venv = MakeCPUAsyncConstructor(num_cpus)(factories, observation_space, action_space)
        self._finalizer = weakref.finalize(self, _shutdown, self.venv)
        self.closed = False
        super().__init__(self.layout.num_envs, observation_space, action_space)
        n = self.layout.num_envs
        self.alive_mask = np.ones(n, dtype=bool)
        self._track_alive = agent_death == "mask"
        self._masks: list[np.ndarray] | None = None
        self._ep_returns = np.zeros(n, dtype=np.float64)
        self._ep_lengths = np.zeros(self.layout.n_copies, dtype=np.int64)
        self._ep_start = np.full(self.layout.n_copies, time.time())
        self._t_start = time.time()
        self.episode_counts = np.zeros(self.layout.n_copies, dtype=np.int64)
        self._writer = (
            ResultsWriter(f"{monitor_dir}/monitor.csv", header={"t_start": self._t_start, "env_id": env_id})
            if monitor_dir is not None
            else None
        )
        #: env id, env kwargs and VecEnv options, recorded in saved zips (filled by ``make_vec_env``)
        self.scenario: dict[str, Any] = {"env_id": env_id or None, "env_kwargs": {}, "vec_env_kwargs": wrapper_kwargs}
        self._base_seed: int | None = None
        self._actions: np.ndarray | None = None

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
        """:return: first observations of every slot"""
        self._check_open()
        options = dict(self._options[0]) if self._options and self._options[0] else {}
        if self._base_seed is not None:
            options[SEED_OPTION] = self._base_seed
            self._base_seed = None
        obs, infos = self.venv.reset(seed=None, options=options or None)
        self._reset_options()
        self.reset_infos = list(infos)
        self._ep_returns[:] = 0.0
        self._ep_lengths[:] = 0
        self._ep_start[:] = time.time()
        self.alive_mask[:] = True
        self._update_masks(self.reset_infos)
        return obs

    # ---------------------------------------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: one action per slot"""
        self._check_open()
        self._actions = actions
        self.venv.step_async(actions)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """
        :param actions: one action per slot
        :return: observations, rewards, bool dones and infos of every slot (auto-reset per copy)
        """
        self.step_async(actions)
        return self.step_wait()

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """:return: observations, rewards, bool dones and infos of every slot (auto-reset per copy)"""
        obs, rewards, terms, truncs, infos = self.venv.step_wait()
        terms = np.asarray(terms, dtype=bool)
        truncs = np.asarray(truncs, dtype=bool)
        dones = terms | truncs
        infos = list(infos)
        self._ep_returns += rewards
        self._ep_lengths += 1
        if self._track_alive:
            for i, info in enumerate(infos):
                if info.get("alive") is False:
                    self.alive_mask[i] = False
        if dones.any():
            time_limit = truncs & ~terms
            for slot in np.flatnonzero(dones):
                info = dict(infos[slot])  # SuperSuit may share one dict between slots
                info["TimeLimit.truncated"] = bool(time_limit[slot])
                infos[slot] = info
            copy_done = self.layout.reshape(dones).all(axis=1)
            for copy in np.flatnonzero(copy_done):
                self._finish_episode(int(copy), infos)
        if self._masks is not None:
            self._update_masks(infos)
        return obs, rewards, dones, infos

    def _finish_episode(self, copy: int, infos: list[dict[str, Any]]) -> None:
        n = self.layout.n_agents
        first = copy * n
        returns = self._ep_returns[first : first + n]
        episode: dict[str, Any] = {
            "r": round(float(returns.mean()), 6),
            "r_sum": round(float(returns.sum()), 6),
            "r_agents": [round(float(x), 6) for x in returns],
            "l": int(self._ep_lengths[copy]),
            "t": round(time.time() - self._t_start, 6),
            "copy": copy,
        }
        for info in infos[first : first + n]:
            metrics = info.get("metrics")
            if isinstance(metrics, dict):
                episode["metrics"] = dict(metrics)
                break
        infos[first]["episode"] = episode
        if self._writer is not None:
            self._writer.write_row({k: episode[k] for k in ("r", "l", "t")})
        self._ep_returns[first : first + n] = 0.0
        self._ep_lengths[copy] = 0
        self.alive_mask[first : first + n] = True
        self.episode_counts[copy] += 1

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
        masks = [np.ones(int(self.action_space.n), dtype=bool) for _ in range(self.num_envs)]
        if not isinstance(self.venv, ProcConcatVec):  # env-provided `action_mask(agent)` methods, in-process only
            for copy, sub in enumerate(self.venv.vec_envs):
                for j, mask in enumerate(sub.par_env.action_masks()):
                    if mask is not None:
                        masks[copy * self.layout.n_agents + j] = np.asarray(mask, dtype=bool)
        return masks

    def action_masks(self) -> list[np.ndarray]:
        """:return: the action mask of every slot, from ``info["action_mask"]`` (all ones where the env gives none)"""
        if self._masks is None:
            return self._default_masks()
        return list(self._masks)

    # -------------------------------------------------------------------------------- attribute access
    def _copies(self, indices: VecEnvIndices) -> list[AgentSlotsWrapper]:
        if isinstance(self.venv, ProcConcatVec):
            raise NotImplementedError(
                "get_attr/set_attr/env_method reach env copies only in-process: build the VecEnv with num_cpus=0 "
                "(only render_mode and action_masks are answered with worker processes)"
            )
        n = self.layout.n_agents
        return [self.venv.vec_envs[i // n].par_env for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """:return: the attribute of the copy of each slot"""
        count = len(list(self._get_indices(indices)))
        if attr_name == "render_mode":
            return [self._render_mode] * count
        if attr_name == "action_masks":
            return [self.action_masks] * count
        return [getattr(env, attr_name) for env in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the copy of each slot."""
        for env in self._copies(indices):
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
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._copies(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """:return: False for each slot (PettingZoo copies are not gymnasium-wrapped)"""
        return [False for _ in self._get_indices(indices)]

    # -------------------------------------------------------------------------------------- render, close
    def get_images(self) -> Sequence[np.ndarray | None]:
        """:return: the rendering of copy 0 (an ``rgb_array`` env renders its whole scene once per copy)"""
        return [self.venv.render()]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """:return: copy 0's frame for ``rgb_array`` envs"""
        self._check_open()
        return self.venv.render()

    def close(self) -> None:
        """Close every copy and stop worker processes; safe to call twice."""
        if self.closed:
            return
        self.closed = True
        self._finalizer()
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
