"""
The wind-guided reward term of AVW-PPO, computed from the env's step infos (SPEC 2.3):

    r_wind,t = w_wind * h_t * cos(theta_{a_t} - theta_up,t)

with ``h_t`` the detection flag after the move, ``theta_{a_t}`` the heading of the move just made and ``theta_up,t``
the upwind direction, that of ``-w_s`` (the anemometer reading after the move). Moving straight upwind inside the
plume earns ``+w_wind``, crosswind 0, downwind ``-w_wind``; outside the plume the term is 0. The env does not add it
(SPEC 2.3: it belongs to the algorithm); :class:`WindBonusWrapper` adds it to the rewards that AVW-PPO's rollout
collection sees and keeps its own tally, so the task reward (``rollout/ep_rew_mean``, the episode statistics) stays
the env's.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

#: Info keys the term reads: the anemometer reading (m/s), the detection flag, the heading of the last move (rad).
WIND_KEY, DETECTED_KEY, HEADING_KEY = "wind", "detected", "heading"


class MissingWindInfoError(KeyError):
    """The env's infos lack what the wind-guided term reads."""

    def __str__(self) -> str:
        return str(self.args[0])


def wind_bonus(
    infos: Sequence[dict[str, Any]], w_wind: float, actions: np.ndarray | None = None, n_headings: int = 8
) -> np.ndarray:
    """
    The wind-guided term of every VecEnv slot for one step (SPEC 2.3, module docstring).

    :param infos: the step's infos, one per slot, with ``wind`` (2 floats), ``detected`` and ``heading`` (rad)
    :param w_wind: the weight ``w_wind``
    :param actions: the actions of the step; used for the heading (``a * 2 pi / n_headings``) when an info has none
    :param n_headings: headings of the action space (fallback above)
    :return: ``(n_slots,)`` float32 bonuses (0 where nothing is detected or the anemometer reads exactly 0)
    :raises MissingWindInfoError: if an info has no ``wind`` or ``detected``, or neither ``heading`` nor an action
    """
    n = len(infos)
    out = np.zeros(n, dtype=np.float32)
    if w_wind == 0.0:
        return out
    for i, info in enumerate(infos):
        if WIND_KEY not in info or DETECTED_KEY not in info:
            raise MissingWindInfoError(
                f"AVWPPO's wind-guided reward (w_wind={w_wind}) reads infos['{WIND_KEY}'] (the local wind vector) and "
                f"infos['{DETECTED_KEY}'] from the env, and slot {i}'s info has keys {sorted(info)}: use an env that "
                "reports them (the OdorSource-* ids) or set w_wind=0"
            )
        if not info[DETECTED_KEY]:
            continue
        if HEADING_KEY in info:
            heading = float(info[HEADING_KEY])
        elif actions is not None:
            heading = float(np.asarray(actions).reshape(n, -1)[i, 0]) * 2.0 * math.pi / n_headings
        else:
            raise MissingWindInfoError(f"slot {i}'s info has no '{HEADING_KEY}' and no action was given")
        wx, wy = (float(v) for v in info[WIND_KEY])
        if wx == 0.0 and wy == 0.0:
            continue  # no upwind direction
        upwind = math.atan2(-wy, -wx)
        # SPEC 2.3: w_wind * h_t * cos(theta_{a_t} - theta_up,t)
        out[i] = w_wind * math.cos(heading - upwind)
    return out


class WindBonusWrapper(VecEnvWrapper):
    """
    Adds :func:`wind_bonus` to the rewards of a VecEnv and tallies it: per step (``step_mean``), and per finished
    episode of each slot (``episode_sums``, the last 100).

    :param venv: the VecEnv (infos with ``wind``, ``detected``, ``heading``)
    :param w_wind: the weight ``w_wind``
    """

    def __init__(self, venv: VecEnv, w_wind: float) -> None:
        super().__init__(venv)
        self.w_wind = float(w_wind)
        space = venv.action_space
        self.n_headings = int(space.n) if isinstance(space, spaces.Discrete) else 8
        self._actions: np.ndarray | None = None
        self._running = np.zeros(self.num_envs)
        self.episode_sums: deque[float] = deque(maxlen=100)
        self.reset_tally()

    def reset_tally(self) -> None:
        """Start a new per-step tally (AVW-PPO calls it at the start of each rollout)."""
        self.total = 0.0
        self.steps = 0

    @property
    def step_mean(self) -> float:
        """Mean bonus per slot-step since :meth:`reset_tally` (nan before any step)."""
        return self.total / self.steps if self.steps else math.nan

    def reset(self) -> VecEnvObs:
        """:return: the first observations (the running episode sums restart)"""
        self._running[:] = 0.0
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: the actions (kept for the heading fallback)"""
        # A copy goes to the env: the rollout buffer stores ``actions`` after the step, and a VecEnv that keeps (and
        # later overwrites, e.g. at a reset) the array it was given must not change what was recorded.
        self._actions = np.array(actions, copy=True)
        self.venv.step_async(self._actions.copy())

    def step_wait(self) -> VecEnvStepReturn:
        """:return: observations, rewards + the wind-guided term, dones, infos"""
        obs, rewards, dones, infos = self.venv.step_wait()
        bonus = wind_bonus(infos, self.w_wind, self._actions, self.n_headings)
        self.total += float(bonus.sum())
        self.steps += len(bonus)
        self._running += bonus
        for i in np.flatnonzero(dones).tolist():
            self.episode_sums.append(float(self._running[i]))
            self._running[i] = 0.0
        return obs, (np.asarray(rewards, dtype=np.float32) + bonus).astype(np.float32), dones, infos
