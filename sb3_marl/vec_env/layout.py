"""Where each agent of each env copy sits in a flattened multi-agent VecEnv."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

EnvLayout = Literal["shared", "joint"]


def team_of(agent: str) -> str:
    """
    The team of a PettingZoo agent name: the part before the last ``_<index>``
    (``"adversary_0"`` -> ``"adversary"``, ``"attacker_1"`` -> ``"attacker"``).

    :param agent: agent name
    :return: team name
    """
    head, sep, tail = agent.rpartition("_")
    return head if sep and tail.isdigit() else agent


@dataclass(frozen=True)
class AgentLayout:
    """
    Index convention of a multi-agent VecEnv: slot ``i = copy * n_agents + agent``,
    so the agents of one copy are contiguous.

    :param n_copies: number of copies of the ParallelEnv
    :param agents: names of the agents of one copy, in slot order (PettingZoo ``possible_agents``)
    :param teams: team of each agent (same order as ``agents``)
    :param learners: for each agent, whether a learning model controls it
    """

    n_copies: int
    agents: tuple[str, ...]
    teams: tuple[str, ...]
    learners: tuple[bool, ...]

    def __post_init__(self) -> None:
        if self.n_copies < 1:
            raise ValueError(f"AgentLayout needs at least one copy, got n_copies={self.n_copies}")
        if not (len(self.agents) == len(self.teams) == len(self.learners)):
            raise ValueError(
                f"AgentLayout: agents ({len(self.agents)}), teams ({len(self.teams)}) and learners "
                f"({len(self.learners)}) must have the same length"
            )

    @classmethod
    def from_agents(cls, n_copies: int, agents: list[str] | tuple[str, ...], learners: Any = None) -> AgentLayout:
        """
        Build a layout, deriving teams from agent names.

        :param n_copies: number of env copies
        :param agents: agent names of one copy
        :param learners: ``None`` (all agents learn), a collection of agent or team names that learn
        :return: the layout
        """
        agents = tuple(agents)
        teams = tuple(team_of(a) for a in agents)
        if learners is None:
            learn = tuple(True for _ in agents)
        else:
            chosen = set(learners)
            unknown = chosen - set(agents) - set(teams)
            if unknown:
                raise ValueError(
                    f"learners {sorted(unknown)} are neither agents {list(agents)} nor teams {sorted(set(teams))}"
                )
            learn = tuple(a in chosen or t in chosen for a, t in zip(agents, teams, strict=True))
        return cls(n_copies=n_copies, agents=agents, teams=teams, learners=learn)

    @property
    def n_agents(self) -> int:
        """Number of agents per copy."""
        return len(self.agents)

    @property
    def num_envs(self) -> int:
        """Number of VecEnv slots (copies x agents)."""
        return self.n_copies * self.n_agents

    @property
    def team_names(self) -> tuple[str, ...]:
        """Distinct team names, in order of first appearance."""
        return tuple(dict.fromkeys(self.teams))

    def slot(self, copy: int, agent: int | str) -> int:
        """
        :param copy: copy index
        :param agent: agent index or name
        :return: the VecEnv slot index
        """
        index = self.agents.index(agent) if isinstance(agent, str) else agent
        return copy * self.n_agents + index

    def locate(self, slot: int) -> tuple[int, str]:
        """
        :param slot: VecEnv slot index
        :return: ``(copy, agent name)`` of that slot
        """
        copy, index = divmod(int(slot), self.n_agents)
        return copy, self.agents[index]

    def reshape(self, array: np.ndarray) -> np.ndarray:
        """
        :param array: array of shape ``(num_envs, ...)``
        :return: view of shape ``(n_copies, n_agents, ...)``
        """
        return array.reshape(self.n_copies, self.n_agents, *array.shape[1:])

    def team_slots(self, team: str) -> np.ndarray:
        """
        :param team: team name
        :return: slot indices of every agent of that team in every copy
        """
        if team not in self.teams:
            raise ValueError(f"unknown team {team!r}; teams are {list(self.team_names)}")
        mask = np.array([t == team for t in self.teams] * self.n_copies)
        return np.flatnonzero(mask)

    def with_copies(self, n_copies: int) -> AgentLayout:
        """:return: the same agents with another number of copies"""
        return AgentLayout(n_copies=n_copies, agents=self.agents, teams=self.teams, learners=self.learners)

    def to_json(self) -> dict[str, Any]:
        """:return: a JSON-serializable description"""
        return {
            "n_copies": self.n_copies,
            "agents": list(self.agents),
            "teams": list(self.teams),
            "learners": list(self.learners),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> AgentLayout:
        """:param data: output of :meth:`to_json`"""
        return cls(
            n_copies=int(data["n_copies"]),
            agents=tuple(data["agents"]),
            teams=tuple(data["teams"]),
            learners=tuple(bool(x) for x in data["learners"]),
        )


class MissingLayoutError(TypeError, ValueError):
    """An algorithm that needs to know which slots form one env copy got a VecEnv without an ``AgentLayout``."""


def layout_of(env: Any, algo: str, n_agents: int | None = None) -> AgentLayout:
    """
    The ``AgentLayout`` of a multi-agent VecEnv (wrappers forward the attribute), checked for an algorithm.

    :param env: the VecEnv
    :param algo: the algorithm's name, for the message
    :param n_agents: agents per copy the model was built for (``None``/0: not checked)
    :return: the layout
    :raises MissingLayoutError: if the env has none, or it does not describe the env's slots
    :raises ValueError: if the agent count differs from the model's
    """
    layout = getattr(env, "layout", None)
    if not isinstance(layout, AgentLayout):
        raise MissingLayoutError(
            f"{algo} needs a multi-agent VecEnv that knows which slots belong to one env copy (an AgentLayout); "
            f"{type(env).__name__} has none. Build the env with sb3_marl.make_vec_env(env_id, n_envs=copies)."
        )
    if getattr(env, "num_envs", layout.num_envs) != layout.num_envs:
        raise MissingLayoutError(
            f"the VecEnv has {env.num_envs} slots but its layout describes {layout.num_envs} "
            f"({layout.n_copies} copies x {layout.n_agents} agents): do not wrap it in slot-changing wrappers"
        )
    if n_agents and layout.n_agents != n_agents:
        raise ValueError(
            f"this {algo} model was built for {n_agents} agents per copy, the env has {layout.n_agents} "
            f"({list(layout.agents)})"
        )
    return layout
