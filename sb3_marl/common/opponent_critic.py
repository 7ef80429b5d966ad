"""
The centralized critic that also sees the other team (team training on a
:class:`~sb3_marl.vec_env.team_vec_env.TeamVecEnv`, SPEC B12), one concept for MADDPG and MAPPO.

A team view reports ``n_opponents``, the other team's agents per env copy; a critic that sees them
(``critic_sees_opponents=True``, the default of both algorithms) reads their observations (and, for MADDPG, their
actions) beside its own team's. ``critic_sees_opponents=False`` keeps the critic of a single-team run, whose weights a
saved single-team model can then provide (``teams.<team>.init_critic``). Off team views both are the same: no
opponents.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CRITIC_SEES_OPPONENTS", "critic_opponents", "env_opponents"]

#: the keyword argument (and team-config key) of both algorithms
CRITIC_SEES_OPPONENTS = "critic_sees_opponents"


def env_opponents(env: Any) -> int:
    """:return: the other team's agents per copy that ``env`` reports (0 off team views)"""
    return int(getattr(env, "n_opponents", 0))


def critic_opponents(env: Any, critic_sees_opponents: bool) -> int:
    """
    :param env: the model's env (a team view, another VecEnv, or None)
    :param critic_sees_opponents: whether the critic also sees the other team
    :return: the other team's agents per copy that the critic reads on ``env``
    """
    return env_opponents(env) if critic_sees_opponents and env is not None else 0
