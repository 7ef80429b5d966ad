"""
The shared multi-agent VecEnv of team training, and the turn-taking of its teams.

``JointStepper`` owns the shared env (every agent of every copy); each team acts on it through its own view
(:class:`~sb3_marl.vec_env.team_vec_env.TeamVecEnv`). The joint step of the shared env runs once every team has acted
for this step. A team whose actions are still missing is asked for them by handing it the turn
(:meth:`JointStepper.step_team`): the models run one at a time, in a fixed order, each in its own thread
(:mod:`sb3_marl.teams.team_training`), so a run is reproducible for a seed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np

from sb3_marl.vec_env.base import MultiAgentVecEnv, StepReturn
from sb3_marl.vec_env.team_step import team_step_result

#: What acts for a team whose model has finished learning while the other still learns: ``obs -> actions``.
FallbackActor = Callable[[np.ndarray], np.ndarray]
#: A scripted policy of the shared env (e.g. :func:`sb3_marl.evaluation.reference_policy`): observations of every slot
#: -> actions of every slot.
ScriptedActor = Callable[[np.ndarray], np.ndarray]


class TeamTrainingAborted(RuntimeError):
    """The other team's model stopped with an error: this one stops too."""


class JointStepper:
    """
    The shared env and the turn-taking of its teams.

    :param env: a multi-agent VecEnv with at least two teams (e.g. ``DefenseAttackTeams-5v3-v0``)
    :param teams: the teams that act through views, in turn order (default: every team of the layout)
    """

    def __init__(self, env: MultiAgentVecEnv, teams: Sequence[str] | None = None) -> None:
        layout = env.layout
        self.env = env
        self.layout = layout
        self.teams = tuple(teams if teams is not None else layout.team_names)
        missing = [team for team in layout.team_names if team not in self.teams]
        if missing or len(set(self.teams)) != len(self.teams):
            raise ValueError(
                f"JointStepper needs every team of the env once: env teams {list(layout.team_names)}, got {teams}"
            )
        self.slots = {team: layout.team_slots(team) for team in self.teams}
        agents = np.arange(layout.n_agents)
        self.agent_index = {team: agents[[t == team for t in layout.teams]] for team in self.teams}
        #: team -> the other teams' slots, copy by copy (shared env's agent order within a copy)
        self.opponent_slots = {
            team: (np.arange(layout.n_copies)[:, None] * layout.n_agents + np.setdiff1d(agents, own)[None, :]).reshape(-1)
            for team, own in self.agent_index.items()
        }
        self._cond = threading.Condition()
        self._turn = self.teams[0]
        self._actions: dict[str, np.ndarray | None] = dict.fromkeys(self.teams)
        self._results: dict[str, StepReturn | None] = dict.fromkeys(self.teams)
        self._reset_obs: dict[str, np.ndarray | None] = dict.fromkeys(self.teams)
        self._finished: set[str] = set()
        self._fallback: dict[str, FallbackActor] = {}
        self._aborted: BaseException | None = None
        self._obs: np.ndarray | None = None
        self._open = set(self.teams)
        self._arrived: set[str] = set()
        self._meetings = 0
        self.n_steps = 0
        #: team -> (its slots in the scripted copies, the scripted policy that acts there): :meth:`script`
        self.scripted: dict[str, tuple[np.ndarray, ScriptedActor]] = {}
        #: team -> the same slots as a set (looked up for every slot of every step)
        self._scripted_slots: dict[str, frozenset[int]] = {}

    def script(self, team: str, copies: Sequence[int], actor: ScriptedActor) -> None:
        """
        Let a scripted policy play ``team`` in some env copies (opponent mixing: e.g. rule attackers in half of
        the copies, so that the defenders keep meeting them while they learn against the learned attackers).

        The team's model still acts there, but the joint step executes the scripted actions; the model's view reports
        them in its infos (``executed_action``, per slot) so that an off-policy model stores what was executed, and
        the other team's ``opponent_actions`` are the executed ones too.

        :param team: the team
        :param copies: indices of the env copies the scripted policy plays (not all of them)
        :param actor: observations of every slot of the shared env -> actions of every slot
        :raises ValueError: for an unknown team or copies outside ``[0, n_copies)``, or all of them
        """
        if team not in self.teams:
            raise ValueError(f"unknown team {team!r}; the teams are {list(self.teams)}")
        chosen = np.unique(np.asarray(copies, dtype=np.int64))
        n_copies = self.layout.n_copies
        if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= n_copies or chosen.size == n_copies:
            raise ValueError(
                f"scripted copies of {team!r} must be some, not all, of the {n_copies} env copies 0..{n_copies - 1}, "
                f"got {list(np.asarray(copies).tolist())}"
            )
        slots = (chosen[:, None] * self.layout.n_agents + self.agent_index[team][None, :]).reshape(-1)
        self.scripted[team] = (slots, actor)
        self._scripted_slots[team] = frozenset(slots.tolist())

    # ---------------------------------------------------------------------------------- turn-taking
    def wait_turn(self, team: str) -> None:
        """Block until ``team`` may run (the caller's thread holds no turn before)."""
        with self._cond:
            self._cond.wait_for(lambda: self._turn == team or self._aborted is not None)
            self._raise_if_aborted()

    def _raise_if_aborted(self) -> None:
        if self._aborted is not None:
            raise TeamTrainingAborted(f"the other team stopped: {self._aborted!r}") from self._aborted

    def _pass_turn(self, team: str) -> None:
        """Give the turn to the next team (after ``team``) that has not acted for this step and still learns."""
        order = self.teams[self.teams.index(team) + 1 :] + self.teams[: self.teams.index(team) + 1]
        for other in order:
            if other != team and other not in self._finished and self._actions[other] is None:
                self._turn = other
                self._cond.notify_all()
                return
        raise AssertionError("no team to hand the turn to")  # pragma: no cover - step_team checks first

    def finish(self, team: str, fallback: FallbackActor) -> None:
        """
        ``team``'s model stopped learning; from now on ``fallback`` acts for it, and the turn goes on.

        :param team: the team
        :param fallback: ``obs -> actions`` of the team's slots (its final policy)
        """
        with self._cond:
            self._arrived.clear()
            self._finished.add(team)
            self._fallback[team] = fallback
            learning = [t for t in self.teams if t not in self._finished]
            if not learning:
                return
            if self._obs is not None and all(self._actions[t] is not None for t in learning):
                self._joint_step()  # the others were waiting for this team's actions
            if self._turn == team:
                order = self.teams[self.teams.index(team) + 1 :] + self.teams[: self.teams.index(team)]
                self._turn = next(t for t in order if t in learning)
            self._cond.notify_all()

    def rendezvous(self, team: str) -> bool | None:
        """
        Meet every other team at this env step, each at a point where it has taken in every step so far and not chosen
        its next actions yet (a rollout start), so that a snapshot of all the models describes one moment (team
        checkpoints, :mod:`sb3_marl.teams.team_checkpoints`).

        The caller holds the turn. While some team has not arrived, the turn goes to it and the caller waits; the
        meeting fails when that team acts (or stops learning) instead, i.e. when it cannot reach such a point before
        the next joint step, and at once when some team has acted for the next step already or has finished.

        :param team: the calling team
        :return: True in the last team to arrive (every other team waits at the meeting: the caller takes the
            snapshot, then goes on and the others resume as their turns come), False in a team that waited for a
            meeting that took place, None when there is no meeting
        """
        with self._cond:
            self._raise_if_aborted()
            if self._finished or any(self._actions[t] is not None for t in self.teams):
                self._arrived.clear()
                return None
            self._arrived.add(team)
            missing = [t for t in self.teams if t not in self._arrived]
            if not missing:
                self._arrived.clear()
                self._meetings += 1
                return True
            meetings = self._meetings
            order = self.teams[self.teams.index(team) + 1 :] + self.teams[: self.teams.index(team)]
            self._turn = next(t for t in order if t in missing)
            self._cond.notify_all()
            self._cond.wait_for(lambda: self._turn == team or self._aborted is not None)
            self._arrived.discard(team)
            self._raise_if_aborted()
            return False if self._meetings > meetings else None

    def restore(self, n_steps: int, turn: str, obs: np.ndarray | None = None) -> None:
        """
        Continue a run from a snapshot (:meth:`rendezvous`): the step counter, the team that acts first and the
        shared env's current observations.

        :param n_steps: joint steps taken
        :param turn: the team that went on first after the snapshot
        :param obs: the shared env's observations (all slots) when it is in the snapshot's state; None when it will
            be reset by the next ``learn``
        """
        if turn not in self.teams:
            raise ValueError(f"unknown team {turn!r}; the teams are {list(self.teams)}")
        with self._cond:
            self.n_steps = int(n_steps)
            self._turn = turn
            self._obs = obs
            for team in self.teams:
                self._actions[team] = None
                self._results[team] = None
                self._reset_obs[team] = None

    def abort(self, error: BaseException) -> None:
        """Stop every team (one model raised)."""
        with self._cond:
            if self._aborted is None:
                self._aborted = error
            self._cond.notify_all()

    # ----------------------------------------------------------------------------------- the env
    def seed(self, seed: int | None) -> Sequence[int | None]:
        """Seed the shared env (at its next real reset)."""
        return self.env.seed(seed)

    def reset_team(self, team: str) -> np.ndarray:
        """
        The first observations of ``team``'s slots. The first team to ask resets the shared env; the others get the
        observations of that same reset (SB3 resets at the start of every ``learn``).
        """
        with self._cond:
            cached = self._reset_obs[team]
            if cached is not None:
                self._reset_obs[team] = None
                return cached
            obs = self.env.reset()
            self._obs = obs
            for other in self.teams:
                self._actions[other] = None
                self._results[other] = None
                self._reset_obs[other] = None if other == team else obs[self.slots[other]]
            return obs[self.slots[team]]

    def opponent_observations(self, team: str) -> np.ndarray:
        """
        The other teams' current observations: those of the last reset, or of the last joint step (after the
        auto-reset of a finished copy, i.e. the next episode's first ones). Read by ``team`` after its ``reset`` or
        ``step`` returned and before it acts again, they belong to the same time step as its own observations: the
        shared env cannot step in between, since the next joint step needs ``team``'s actions.

        :param team: the asking team
        :return: ``(n_copies, n_opponents, *obs_shape)``, the shared env's agent order within a copy
        :raises RuntimeError: before the shared env's first reset
        """
        with self._cond:
            if self._obs is None:
                raise RuntimeError(
                    f"the {team} view asked for the opponents' observations before the shared env was reset: reset it first"
                )
            opp = np.asarray(self._obs)[self.opponent_slots[team]]
            return opp.reshape(self.layout.n_copies, -1, *opp.shape[1:])

    def step_team(self, team: str, actions: np.ndarray) -> StepReturn:
        """
        Store ``team``'s actions; run the joint step once every learning team has acted (finished teams act with
        their fallback), else hand the turn to a team that has not acted and wait for this team's results.

        :param team: the team
        :param actions: one action per slot of the team
        :return: the team's observations, rewards, dones and infos
        """
        with self._cond:
            self._raise_if_aborted()
            self._arrived.clear()  # a team that acts ends a pending rendezvous
            self._actions[team] = np.asarray(actions)
            pending = [t for t in self.teams if t not in self._finished and self._actions[t] is None]
            if pending:
                self._pass_turn(team)
                self._cond.wait_for(lambda: (self._turn == team and self._results[team] is not None) or self._aborted)
                self._raise_if_aborted()
            else:
                self._joint_step()
            result = self._results[team]
            assert result is not None
            self._results[team] = None
            return result

    def _joint_step(self) -> None:
        assert self._obs is not None, "reset the env before stepping it"
        prev = self._obs
        joint: np.ndarray | None = None
        for team in self.teams:
            actions = self._actions[team]
            if actions is None:  # a finished team: its final policy acts
                actions = np.asarray(self._fallback[team](prev[self.slots[team]]))
            if joint is None:
                joint = np.zeros((self.layout.num_envs, *actions.shape[1:]), dtype=actions.dtype)
            joint[self.slots[team]] = actions
        assert joint is not None
        for slots, actor in self.scripted.values():
            joint[slots] = np.asarray(actor(prev), dtype=joint.dtype)[slots]
        step = self.env.step(joint)
        self._obs = step[0]
        self.n_steps += 1
        for team in self.teams:
            own, executed = self.agent_index[team], self._scripted_slots.get(team)
            self._results[team] = team_step_result(self.layout, own, self.slots[team], prev, joint, step, executed)
            self._actions[team] = None

    def close_team(self, team: str) -> None:
        """Close the shared env once every view is closed."""
        self._open.discard(team)
        if not self._open:
            self.env.close()
