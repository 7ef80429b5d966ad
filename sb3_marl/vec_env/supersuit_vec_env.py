"""
SB3 VecEnv over SuperSuit's converters (``pettingzoo_env_to_vec_env_v1`` + SuperSuit's concatenation of copies).

What it fixes of SuperSuit 3.11's own SB3 wrapper (``concat_vec_envs_v1(..., base_class="stable_baselines3")``):

- ``seed()`` crashed (``'ConcatVecEnv' object has no attribute 'seed'``): the seed is stored and applied at the next
  ``reset()``, copy ``k`` getting ``seed + k`` also with worker processes (SuperSuit gives duplicates there);
- ``infos[i]["TimeLimit.truncated"]`` was never set, so SB3 never bootstrapped at ``max_cycles``: it is set to
  ``truncated and not terminated`` on every done slot, as SB3's own VecEnvs do;
- dones were uint8: they are bool;
- worker processes hung (10 s per ``close()``, forever at interpreter exit): they are told to terminate and joined;
- episode statistics: one entry per finished copy episode (not per agent), see ``MultiAgentVecEnv``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices
from supersuit.vector import MakeCPUAsyncConstructor, MarkovVectorEnv
from supersuit.vector.multiproc_vec import ProcConcatVec

from sb3_marl.vec_env.agent_slots_wrapper import SEED_OPTION, AgentSlotsWrapper
from sb3_marl.vec_env.base import MultiAgentVecEnv, StepReturn
from sb3_marl.vec_env.layout import AgentLayout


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


class SuperSuitVecEnv(MultiAgentVecEnv):
    """
    Multi-agent SB3 VecEnv over SuperSuit: one slot per agent of each copy, slot ``i = copy * n_agents + agent``.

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
        render_mode = probe.render_mode
        observation_space, action_space = probe.observation_space, probe.action_space
        probe.close()
        factories = [_CopyFactory(env_fn, k, wrapper_kwargs) for k in range(n_copies)]
        self.venv = MakeCPUAsyncConstructor(min(num_cpus, n_copies))(factories, observation_space, action_space)
        self._finalizer = weakref.finalize(self, _shutdown, self.venv)
        layout = AgentLayout.from_agents(n_copies, agents, learners)
        super().__init__(
            layout, observation_space, action_space, render_mode, monitor_dir, env_id, track_alive=agent_death == "mask"
        )
        self.scenario["vec_env_kwargs"] = wrapper_kwargs

    def reset(self) -> np.ndarray:
        """:return: first observations of every slot"""
        self._check_open()
        options = dict(self._options[0]) if self._options and self._options[0] else {}
        seed = self._take_seed()
        if seed is not None:
            options[SEED_OPTION] = seed
        obs, infos = self.venv.reset(seed=None, options=options or None)
        self._after_reset(list(infos))
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: one action per slot"""
        self._check_open()
        self.venv.step_async(actions)

    def step_wait(self) -> StepReturn:
        """:return: observations, rewards, bool dones and infos of every slot (auto-reset per copy)"""
        obs, rewards, terms, truncs, infos = self.venv.step_wait()
        dones, infos = self._postprocess(rewards, terms, truncs, list(infos))
        return obs, rewards, dones, infos

    def _default_masks(self) -> list[np.ndarray]:
        masks = super()._default_masks()
        if not isinstance(self.venv, ProcConcatVec):  # env-provided `action_mask(agent)` methods, in-process only
            for copy, sub in enumerate(self.venv.vec_envs):
                for j, mask in enumerate(sub.par_env.action_masks()):
                    if mask is not None:
                        masks[copy * self.layout.n_agents + j] = np.asarray(mask, dtype=bool)
        return masks

    def _copy_envs(self, indices: VecEnvIndices) -> list[Any]:
        if isinstance(self.venv, ProcConcatVec):
            raise NotImplementedError(
                "get_attr/set_attr/env_method reach env copies only in-process: build the VecEnv with num_cpus=0 "
                "(only render_mode and action_masks are answered with worker processes)"
            )
        n = self.layout.n_agents
        return [self.venv.vec_envs[i // n].par_env for i in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray | None]:
        """:return: the rendering of copy 0"""
        return [self.venv.render()]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """:return: copy 0's frame for ``rgb_array`` envs"""
        self._check_open()
        return self.venv.render()

    def _close_backend(self) -> None:
        self._finalizer()
