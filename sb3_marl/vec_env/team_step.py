"""
A team's share of one joint step of the shared env (:class:`~sb3_marl.vec_env.joint_stepper.JointStepper`).

The team gets its own slots' observations, rewards and dones. Centralized critics that must see the other team
(SPEC B12) read it from the infos of the first slot of each copy: ``opponent_obs`` (the other team's observations
when the actions were chosen), ``opponent_actions`` (the actions it sent) and ``opponent_next_obs`` (its next
observations, terminal ones at an episode end), arrays of shape ``(n_opponents, ...)`` in the shared env's agent
order. ``JointReplayBuffer(n_opponents=K)`` stores them. The same infos hold the team's own ``agent_active`` flags and
its own episode returns.
"""

from __future__ import annotations

import numpy as np

from sb3_marl.vec_env.base import StepReturn
from sb3_marl.vec_env.info_keys import AGENT_ACTIVE_KEY, EXECUTED_ACTION_KEY
from sb3_marl.vec_env.layout import AgentLayout


def team_step_result(
    layout: AgentLayout,
    own: np.ndarray,
    slots: np.ndarray,
    prev: np.ndarray,
    joint: np.ndarray,
    step: StepReturn,
    executed: frozenset[int] | None = None,
) -> StepReturn:
    """
    :param layout: the shared env's layout
    :param own: the team's agent indices within a copy
    :param slots: the team's slots in the shared env (``layout.team_slots(team)``)
    :param prev: the shared env's observations the actions were chosen on (all slots)
    :param joint: the actions the shared env executed (all slots)
    :param step: what the shared env's step returned (all slots)
    :param executed: the team's slots where a scripted policy acted (their infos get ``executed_action``)
    :return: the team's observations, rewards, dones and infos
    """
    obs, rewards, dones, infos = step
    n = layout.n_agents
    others = np.setdiff1d(np.arange(n), own)
    team_infos = [infos[s] for s in slots]
    if executed is not None:
        team_infos = [
            {**info, EXECUTED_ACTION_KEY: joint[s]} if s in executed else info
            for s, info in zip(slots.tolist(), team_infos, strict=True)
        ]
    per_copy = len(own)
    done_copies: np.ndarray = np.asarray(layout.reshape(dones).all(axis=1))
    for copy in range(layout.n_copies):
        first = copy * per_copy
        info = dict(team_infos[first])
        opp_slots = copy * n + others
        next_obs = obs[opp_slots]
        if done_copies[copy]:
            next_obs = np.stack([infos[s].get("terminal_observation", obs[s]) for s in opp_slots])
        info["opponent_obs"] = prev[opp_slots]
        info["opponent_actions"] = joint[opp_slots]
        info["opponent_next_obs"] = next_obs
        shared_active = infos[copy * n].get(AGENT_ACTIVE_KEY)
        if shared_active is not None:
            info[AGENT_ACTIVE_KEY] = np.asarray(shared_active, dtype=bool)[own]
        episode = infos[copy * n].get("episode")
        if episode is not None:
            per_agent = [episode["r_agents"][j] for j in own.tolist()]
            info["episode"] = {
                **episode,
                "r": float(np.mean(per_agent)),
                "r_sum": float(np.sum(per_agent)),
                "r_agents": per_agent,
            }
        elif "episode" in info:
            del info["episode"]
        team_infos[first] = info
    return obs[slots], rewards[slots], dones[slots], team_infos
