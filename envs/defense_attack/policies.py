"""
Scripted reference policies of the defense-and-attack game (SPEC 3.4), acting on observations only.

- ``greedy``: greedy-intercept defenders: Hungarian assignment (scipy) of defenders to the active attackers' lead
  points ``p + 0.3 v``, then pursuit at full thrust; spare defenders chase the nearest lead point. Every defender
  rebuilds the whole assignment from its own observation (positions of all players), so the team agrees without
  communicating. Attacker slots (``DefenseAttackTeams`` ids) get the rule attackers' action.
- ``rule``: attackers head straight for the zone; defender slots get ``stop``.
- ``evasive``: attackers head for the zone, deflected away from the defenders near them; defender slots get ``stop``.
  A scripted upper reference for learned attackers: the rule is not a best response to trained defenders
  (``python -m sb3_marl.experiments evasion``).
- random defenders are ``action_space.sample()`` (the CLI's ``--policy random``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from envs.core.actions import STOP
from envs.defense_attack.config import DefenseAttackConfig

LEAD_TIME = 0.3
#: The evasive attackers' defaults: defenders closer than ``EVASION_RADIUS`` push an attacker away with weight
#: ``EVASION_WEIGHT * (1 - distance / radius)``, a share ``EVASION_TANGENT`` of it sideways (around the defender, on
#: the zone's side) rather than straight away. The best point of ``sb3_marl.experiments.table3.evasion``'s grid against
#: Table 2's tuned MADDPG defenders on its tuning seeds, in 5v3 and in 6v4 alike (``results/evasion.md``).
EVASION_RADIUS = 0.5
EVASION_WEIGHT = 0.5
EVASION_TANGENT = 0.0


def direction_to_simplex(direction: np.ndarray) -> np.ndarray:
    """
    The simplex action whose eq. (5) force points along ``direction`` at full thrust (``stop`` where it is zero).

    :param direction: ``(K, 2)``
    :return: ``(K, 5)`` actions ``[left, right, up, down, stop]``
    """
    dx, dy = direction[:, 0], direction[:, 1]
    out = np.stack([np.maximum(-dx, 0), np.maximum(dx, 0), np.maximum(dy, 0), np.maximum(-dy, 0), np.zeros_like(dx)], axis=1)
    total = out.sum(axis=1, keepdims=True)
    still = total[:, 0] <= 1e-12
    out = np.divide(out, total, out=np.zeros_like(out), where=total > 1e-12)
    out[still, STOP] = 1.0
    return out.astype(np.float32)


def rule_directions(rows: np.ndarray) -> np.ndarray:
    """:return: ``(K, 2)``: the rule's heading, straight at the zone centre, for attacker observations ``(K, obs_dim)``"""
    return -np.asarray(rows)[:, 0:2]


def evasive_directions(
    rows: np.ndarray,
    n_attackers: int,
    n_defenders: int,
    radius: float = EVASION_RADIUS,
    weight: float = EVASION_WEIGHT,
    tangent: float = EVASION_TANGENT,
) -> np.ndarray:
    """
    The evasive attackers' heading: the unit vector at the zone plus a push from every defender within ``radius``.

    :param rows: ``(K, obs_dim)`` attacker observations (Appendix A: own ``[x, y, vx, vy]``, the other attackers,
        then ``[x_self - x_d, y_self - y_d, vx_d, vy_d]`` per defender)
    :param n_attackers: N
    :param n_defenders: M
    :param radius: defenders farther than this are ignored
    :param weight: weight of the push against the unit heading at the zone
    :param tangent: share of the push that goes around the defender (towards the zone's side) instead of away
    :return: ``(K, 2)`` directions
    """
    rows = np.asarray(rows, dtype=np.float64)
    zone = -rows[:, 0:2]
    zone = zone / np.maximum(np.linalg.norm(zone, axis=1, keepdims=True), 1e-12)
    start = 4 + 4 * (n_attackers - 1)
    away = rows[:, start : start + 4 * n_defenders].reshape(len(rows), n_defenders, 4)[..., :2]  # self - defender
    dist = np.linalg.norm(away, axis=-1, keepdims=True)
    away = away / np.maximum(dist, 1e-12)
    around = np.stack([-away[..., 1], away[..., 0]], axis=-1)
    around *= np.where(np.einsum("kmd,kd->km", around, zone) < 0, -1.0, 1.0)[..., None]  # pass on the zone's side
    closeness = np.clip(1.0 - dist / radius, 0.0, None)
    push = (closeness * ((1.0 - tangent) * away + tangent * around)).sum(axis=1)
    return zone + weight * push


def _decode_defender(row: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Own position and velocity, attackers' positions and velocities, from a defender's observation (Appendix A)."""
    own_p, own_v = row[0:2], row[2:4]
    attackers = row[4 : 4 + 4 * n].reshape(n, 4)
    others = row[4 + 4 * n : 4 + 4 * (n + m - 1)].reshape(m - 1, 4)
    att_p = own_p - attackers[:, :2]
    defenders = np.concatenate([own_p[None], own_p - others[:, :2]])  # self first, then the others
    return own_v, att_p, attackers[:, 2:], defenders


def greedy_intercept_defender(row: np.ndarray, config: DefenseAttackConfig) -> np.ndarray:
    """
    :param row: one defender's observation
    :param config: the game
    :return: its ``(5,)`` action
    """
    n, m = config.n_attackers, config.n_defenders
    own_v, att_p, att_v, defenders = _decode_defender(row, n, m)
    speed = np.linalg.norm(att_v, axis=1)
    active = speed > 0 if speed.any() else np.ones(n, dtype=bool)  # at reset nobody moves yet: all active
    if not active.any():
        return direction_to_simplex(np.zeros((1, 2)))[0]
    lead = (att_p + LEAD_TIME * att_v)[active]
    # A canonical order of the defenders (by position) so that every defender solves the same assignment.
    order = np.lexsort((defenders[:, 1], defenders[:, 0]))
    me = int(np.flatnonzero(order == 0)[0])
    cost = np.linalg.norm(defenders[order][:, None, :] - lead[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    assigned = dict(zip(rows.tolist(), cols.tolist(), strict=True))
    target = lead[assigned[me]] if me in assigned else lead[int(np.argmin(cost[me]))]
    # Steer the velocity towards full speed at the target: thrust along (desired - damped current velocity).
    desired = target - defenders[0]
    desired = desired / max(float(np.linalg.norm(desired)), 1e-12) * config.defender_max_speed
    return direction_to_simplex((desired - own_v * (1 - config.damping))[None])[0]


def rule_attacker(row: np.ndarray) -> np.ndarray:
    """:return: an attacker's action straight at the zone, from its observation"""
    return direction_to_simplex(rule_directions(row[None]))[0]


def _act(
    config: DefenseAttackConfig,
    obs: np.ndarray,
    teams: Sequence[str],
    defender: Callable[[np.ndarray], np.ndarray],
    attacker: Callable[[np.ndarray], np.ndarray] = rule_directions,
) -> np.ndarray:
    if len(teams) != len(obs):
        raise ValueError(f"{len(obs)} observations but {len(teams)} team names")
    actions = np.empty((len(obs), 5), dtype=np.float32)
    attackers = np.fromiter((team == "attacker" for team in teams), dtype=bool, count=len(teams))
    if attackers.any():  # one vectorized call: large batches (replay samples) are labelled by the script too
        actions[attackers] = direction_to_simplex(attacker(np.asarray(obs)[attackers]))
    for i in np.flatnonzero(~attackers):
        actions[i] = defender(obs[i])
    if config.action_type == "discrete":
        return actions.argmax(axis=1)
    return actions


def greedy_policy(config: DefenseAttackConfig, obs: np.ndarray, teams: Sequence[str]) -> np.ndarray:
    """
    :param config: the game
    :param obs: ``(slots, obs_dim)`` observations
    :param teams: team of each slot (``attacker`` / ``defender``)
    :return: greedy-intercept defenders, rule attackers
    """
    return _act(config, obs, teams, lambda row: greedy_intercept_defender(row, config))


def rule_policy(config: DefenseAttackConfig, obs: np.ndarray, teams: Sequence[str]) -> np.ndarray:
    """:return: rule attackers, defenders that stop"""
    return _act(config, obs, teams, _stop)


def evasive_policy(
    config: DefenseAttackConfig,
    obs: np.ndarray,
    teams: Sequence[str],
    radius: float = EVASION_RADIUS,
    weight: float = EVASION_WEIGHT,
    tangent: float = EVASION_TANGENT,
) -> np.ndarray:
    """:return: evasive attackers (:func:`evasive_directions`, same parameters), defenders that stop"""
    n, m = config.n_attackers, config.n_defenders
    return _act(config, obs, teams, _stop, lambda rows: evasive_directions(rows, n, m, radius, weight, tangent))


def _stop(row: np.ndarray) -> np.ndarray:
    return direction_to_simplex(np.zeros((1, 2)))[0]


#: Name -> policy, as the evaluator's ``--policy`` takes them.
REFERENCE_POLICIES: dict[str, Callable[[DefenseAttackConfig, np.ndarray, Sequence[str]], np.ndarray]] = {
    "greedy": greedy_policy,
    "rule": rule_policy,
    "evasive": evasive_policy,
}
