"""NaN / inf guard that names the copy, the agent and the step (``--check-nan``)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_marl.vec_env.layout import AgentLayout


class NonFiniteValueError(ValueError):
    """A NaN or inf reached or left the env."""


class VecCheckNanAgents(VecEnvWrapper):
    """
    Raise on the first NaN or inf in actions, observations or rewards.

    SB3's ``VecCheckNan`` says only "found nan in rewards" with the whole action array; with one slot per agent the
    useful answer is which copy and which agent, at which step, so this wrapper does its own check.

    :param venv: a multi-agent VecEnv with a ``layout`` attribute
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        layout = getattr(venv, "layout", None)
        if not isinstance(layout, AgentLayout):
            raise TypeError("VecCheckNanAgents wraps a multi-agent VecEnv built by sb3_marl.make_vec_env")
        self.layout: AgentLayout = layout
        self.n_steps = 0

    def _check(self, name: str, values: np.ndarray) -> None:
        values = np.asarray(values)
        if not np.issubdtype(values.dtype, np.floating):
            return
        flat = values.reshape(values.shape[0], -1)
        bad = ~np.isfinite(flat).all(axis=1)
        if bad.any():
            slot = int(np.flatnonzero(bad)[0])
            copy, agent = self.layout.locate(slot)
            kind = "NaN" if np.isnan(flat[slot]).any() else "inf"
            raise NonFiniteValueError(
                f"{kind} in {name} of copy {copy} / agent {agent!r} (slot {slot}) at step {self.n_steps}: {values[slot]!r}"
            )

    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: one action per slot, checked first"""
        self._check("actions", actions)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """:return: the step, after checking observations and rewards"""
        obs, rewards, dones, infos = self.venv.step_wait()
        self.n_steps += 1
        self._check("rewards", rewards)
        self._check("observations", obs)  # type: ignore[arg-type]
        return obs, rewards, dones, infos

    def reset(self) -> VecEnvObs:
        """:return: first observations, checked"""
        obs = self.venv.reset()
        self._check("observations (at reset)", obs)  # type: ignore[arg-type]
        return obs
