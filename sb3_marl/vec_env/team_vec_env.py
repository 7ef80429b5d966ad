"""
Per-team views of one multi-agent VecEnv: two models learn in the same games, each on its own team's slots.

``TeamVecEnv`` is an SB3 VecEnv over the slots of one team only (``layout.team_slots(team)``) of the shared env of a
:class:`~sb3_marl.vec_env.joint_stepper.JointStepper`: its observations, rewards, dones and infos are that team's
(with the other team's in the infos, :mod:`sb3_marl.vec_env.team_step`), and it takes that team's actions.
``step_async`` of a view only stores its actions; the joint step of the shared env runs once every team has acted
for this step. A critic that needs the other team's observations *now* (after a reset, or the reset observations
that follow an episode end, which ``opponent_next_obs`` does not hold) asks the view:
:meth:`TeamVecEnv.opponent_observations`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from sb3_marl.vec_env.base import MultiAgentVecEnv, StepReturn
from sb3_marl.vec_env.errors import ClosedVecEnvError
from sb3_marl.vec_env.info_keys import EXECUTED_ACTION_KEY
from sb3_marl.vec_env.joint_stepper import JointStepper, TeamTrainingAborted
from sb3_marl.vec_env.layout import AgentLayout

__all__ = ["EXECUTED_ACTION_KEY", "JointStepper", "TeamTrainingAborted", "TeamVecEnv", "team_views"]


class TeamVecEnv(VecEnv):
    """
    The VecEnv of one team over the shared env of a :class:`JointStepper`.

    :param stepper: the shared env and its turn-taking
    :param team: the team whose slots this view has
    """

    def __init__(self, stepper: JointStepper, team: str) -> None:
        self.stepper = stepper
        self.team = team
        shared = stepper.layout
        agents = tuple(a for a, t in zip(shared.agents, shared.teams, strict=True) if t == team)
        self.layout = AgentLayout(
            n_copies=shared.n_copies, agents=agents, teams=(team,) * len(agents), learners=(True,) * len(agents)
        )
        self.slots = stepper.slots[team]
        #: agents of the other team(s) per copy, in the shared env's order (what a centralized critic adds)
        self.n_opponents = shared.n_agents - len(agents)
        env = stepper.env
        self.scenario: dict[str, Any] = {**env.scenario, "team": team}
        self.closed = False
        self._actions: np.ndarray | None = None
        super().__init__(self.layout.num_envs, env.observation_space, env.action_space)

    def opponent_observations(self) -> np.ndarray:
        """
        :return: ``(n_copies, n_opponents, *obs_shape)``: the other team's observations at the time step of this view's
            last ``reset`` / ``step`` results (:meth:`JointStepper.opponent_observations`)
        """
        self._check_open()
        return self.stepper.opponent_observations(self.team)

    @property
    def alive_mask(self) -> np.ndarray:
        """:return: the shared env's alive mask on this team's slots"""
        return self.stepper.env.alive_mask[self.slots]

    def _check_open(self) -> None:
        if self.closed:
            raise ClosedVecEnvError(f"the {self.team} view was closed")

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the shared env (copy ``k`` gets ``seed + k`` at the next reset)."""
        seeds = list(self.stepper.seed(seed))
        return [seeds[s] for s in self.slots]

    def reset(self) -> np.ndarray:
        """:return: the team's first observations (of the shared env's last reset)"""
        self._check_open()
        obs = self.stepper.reset_team(self.team)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """:param actions: one action per slot of the team"""
        self._check_open()
        self._actions = np.asarray(actions)

    def step_wait(self) -> StepReturn:
        """:return: the team's part of the joint step (waits for the other team's actions)"""
        assert self._actions is not None, "call step_async() before step_wait()"
        actions, self._actions = self._actions, None
        return self.stepper.step_team(self.team, actions)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """:return: the attribute of the copy of each slot (from the shared env)"""
        return self.stepper.env.get_attr(attr_name, self._shared_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the copies of the shared env."""
        self.stepper.env.set_attr(attr_name, value, self._shared_indices(indices))

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the copies of the shared env."""
        return self.stepper.env.env_method(method_name, *method_args, indices=self._shared_indices(indices), **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """:return: False for each slot"""
        return [False for _ in self._get_indices(indices)]

    def _shared_indices(self, indices: VecEnvIndices) -> list[int]:
        return [int(self.slots[i]) for i in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return list(indices)

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """:return: the shared env's frame"""
        return self.stepper.env.render()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """:return: the shared env's frames"""
        return self.stepper.env.get_images()

    def close(self) -> None:
        """Close the view (the shared env closes with the last view)."""
        if not self.closed:
            self.closed = True
            self.stepper.close_team(self.team)


def team_views(env: MultiAgentVecEnv, teams: Sequence[str] | None = None) -> dict[str, TeamVecEnv]:
    """
    :param env: the shared multi-agent VecEnv
    :param teams: teams in turn order (default: the layout's)
    :return: one view per team, over one :class:`JointStepper`
    """
    stepper = JointStepper(env, teams)
    return {team: TeamVecEnv(stepper, team) for team in stepper.teams}
