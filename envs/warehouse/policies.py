"""
Scripted reference policies of the warehouse task (SPEC 1.4 baselines), acting on observations only.

- ``straight_line``: every AGV drives straight at its target with a dead-beat force (the force that would put it on
  the aim point in one step, clipped to what the action can give); when a shelf blocks the straight line, it aims at
  the best visible corner of that shelf grown by the AGV radius. It ignores the other AGVs.
- ``planner``: prioritized space-time A* (``envs.warehouse.planning``) on an occupancy grid of the layout, planned
  once per episode from the first observations of all AGVs of a copy, followed by the same dead-beat controller.
  Stateful (a class): the evaluator builds one per VecEnv and passes ``episode_start``.
- random AGVs are ``action_space.sample()`` (the CLI's ``--policy random``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from envs.core.actions import DOWN, LEFT, RIGHT, STOP, UP
from envs.core.shelves import box_signed_distance
from envs.warehouse.config import WarehouseConfig, parking_point
from envs.warehouse.planning import GridPlan, grid_of, plan_copy

#: How far round a shelf the straight-line controller looks for its next aim point.
LOOKAHEAD = 0.4
#: Clearance (beyond the AGV radius) the line of sight to that aim point keeps from the shelves.
SIGHT_CLEARANCE = 0.01
#: Shelf repulsion of the straight-line controller: range beyond the AGV radius and force per unit of intrusion.
REPULSION_RANGE = 0.03
REPULSION_GAIN = 100.0


def force_to_simplex(force: np.ndarray, alpha: float) -> np.ndarray:
    """
    The simplex action whose eq. (5) force is ``force``, scaled down onto ``|f_x| + |f_y| <= alpha`` (what a
    probability vector can give); the rest of the mass goes to ``stop``.

    :param force: ``(K, 2)``
    :param alpha: force per unit of action
    :return: ``(K, 5)`` actions ``[left, right, up, down, stop]``
    """
    l1 = np.abs(force).sum(axis=1, keepdims=True)
    f = force * np.minimum(1.0, alpha / np.maximum(l1, 1e-12)) / alpha
    out = np.zeros((len(force), 5), dtype=np.float32)
    out[:, LEFT], out[:, RIGHT] = np.maximum(-f[:, 0], 0), np.maximum(f[:, 0], 0)
    out[:, UP], out[:, DOWN] = np.maximum(f[:, 1], 0), np.maximum(-f[:, 1], 0)
    out[:, STOP] = np.clip(1.0 - out[:, :4].sum(axis=1), 0.0, 1.0)
    return out


def deadbeat_force(pos: np.ndarray, vel: np.ndarray, aim: np.ndarray, config: WarehouseConfig) -> np.ndarray:
    """
    The force that puts an AGV on ``aim`` after one step of the MPE integration (SPEC 0.2, no contacts):
    ``p' = p + dt ((1 - damping) v + F dt / m)``.

    :param pos: ``(K, 2)``
    :param vel: ``(K, 2)``
    :param aim: ``(K, 2)``
    :param config: the task
    :return: ``(K, 2)`` forces (not yet clipped)
    """
    c = config
    step = aim - pos
    reach = c.terminal_speed
    length = np.linalg.norm(step, axis=1, keepdims=True)
    step = step * np.minimum(1.0, reach / np.maximum(length, 1e-12))  # no faster than the terminal speed
    return (step / c.dt - (1.0 - c.damping) * vel) * c.physics.mass / c.dt


def segments_hit_boxes(p: np.ndarray, q: np.ndarray, centres: np.ndarray, half: float) -> np.ndarray:
    """
    Slab test of segments against open boxes.

    :param p: ``(M, 2)`` segment starts
    :param q: ``(M, 2)`` segment ends
    :param centres: ``(S, 2)`` box centres
    :param half: half the box side
    :return: ``(M,)``: the segment passes through some box
    """
    if len(centres) == 0:
        return np.zeros(len(p), dtype=bool)
    d = (q - p)[:, None, :]
    lo = centres[None] - half - p[:, None, :]
    hi = centres[None] + half - p[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = lo / d, hi / d
    flat = np.abs(d) < 1e-12  # parallel to a slab: inside it for all t, or never
    inside_slab = (lo < 0) & (hi > 0)
    a = np.where(flat, np.where(inside_slab, -np.inf, np.inf), a)
    b = np.where(flat, np.where(inside_slab, np.inf, -np.inf), b)
    t0 = np.maximum(np.minimum(a, b).max(axis=-1), 0.0)
    t1 = np.minimum(np.maximum(a, b).min(axis=-1), 1.0)
    return np.asarray((t1 - t0 > 1e-9).any(axis=-1))


def straight_line_aim(pos: np.ndarray, goal: np.ndarray, config: WarehouseConfig) -> np.ndarray:
    """
    Where the straight-line controller steers one AGV: straight at its target when no shelf (grown by the AGV
    radius) is in the way; otherwise at the visible free grid cell within ``LOOKAHEAD`` that is closest to the target
    along the floor (the single-agent distance field of ``envs.warehouse.planning``), i.e. round the shelves.

    :param pos: ``(2,)``
    :param goal: ``(2,)`` (its parking point)
    :param config: the task
    :return: ``(2,)``
    """
    centres = config.shelf_centres
    grown = config.shelf_half + config.agent_radius
    if not segments_hit_boxes(pos[None], goal[None], centres, grown - 0.005)[0]:
        return goal
    grid = grid_of(config)
    field = grid.field_to(goal)
    near = np.linalg.norm(grid.centres - pos, axis=-1) <= LOOKAHEAD
    near &= np.isfinite(field)
    rows, cols = np.nonzero(near)
    if len(rows) == 0:
        return goal
    cells = grid.centres[rows, cols]
    visible = ~segments_hit_boxes(np.broadcast_to(pos, cells.shape), cells, centres, grown + SIGHT_CLEARANCE)
    if not visible.any():
        return goal
    values = field[rows, cols] + np.where(visible, 0.0, np.inf)
    return np.asarray(cells[int(np.argmin(values))])


def _decode(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, position and target of each observation row (SPEC 1.3 order)."""
    return obs[:, 0:2].astype(np.float64), obs[:, 2:4].astype(np.float64), (obs[:, 2:4] + obs[:, 4:6]).astype(np.float64)


def _output(actions: np.ndarray, config: WarehouseConfig) -> np.ndarray:
    return actions.argmax(axis=1) if config.action_type == "discrete" else actions


def straight_line_policy(config: WarehouseConfig, obs: np.ndarray, teams: Sequence[str]) -> np.ndarray:
    """
    :param config: the task
    :param obs: ``(slots, obs_dim)`` observations
    :param teams: team of each slot (unused: every slot is an AGV)
    :return: straight-line actions with shelf avoidance
    """
    vel, pos, goal = _decode(obs)
    goal = parking_point(goal, config)
    aim = np.stack([straight_line_aim(p, g, config) for p, g in zip(pos, goal, strict=True)])
    # Round corners at full speed (only the target itself is braked for): aim at least one full step ahead.
    rounding = (aim != goal).any(axis=1)
    if rounding.any():
        ahead = aim[rounding] - pos[rounding]
        length = np.linalg.norm(ahead, axis=1, keepdims=True)
        aim[rounding] = pos[rounding] + ahead / np.maximum(length, 1e-12) * np.maximum(length, config.terminal_speed)
    force = deadbeat_force(pos, vel, aim, config)
    if len(config.shelf_centres):  # a push away from shelves that are closer than the AGV radius plus a margin
        signed, normal = box_signed_distance(pos, config.shelf_centres, config.shelf_half)
        gap = config.agent_radius + REPULSION_RANGE - signed
        force += (normal * (np.maximum(gap, 0.0) * REPULSION_GAIN)[..., None]).sum(axis=1)
    return _output(force_to_simplex(force, config.alpha), config)


class GridPlannerPolicy:
    """
    Prioritized space-time A* planner plus the dead-beat tracking controller.

    At the start of each episode of a copy it plans collision-free grid paths for all its AGVs from their first
    observations (positions and targets); every step each AGV steers towards its path's point one step ahead.
    ``summary()`` reports the plans' sum of costs and its single-agent lower bound, in env steps.

    :param config: the task
    :param teams: team of each slot (one slot per AGV and copy)
    """

    #: Built once per evaluation (``sb3_marl.evaluation.reference_policy``), called with ``episode_start``.
    stateful = True

    def __init__(self, config: WarehouseConfig, teams: Sequence[str]) -> None:
        self.config = config
        self.n_agents = config.n_agents
        self.n_copies = len(teams) // self.n_agents
        self.plans: list[GridPlan | None] = [None] * self.n_copies
        self.t = np.zeros(self.n_copies, dtype=np.int64)
        self.finished: list[GridPlan] = []

    def __call__(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """
        :param obs: ``(n_copies * N, obs_dim)`` observations
        :param episode_start: ``(n_copies * N,)``: which slots start an episode
        :return: the actions of every slot
        """
        n = self.n_agents
        vel, pos, goal = _decode(obs)
        starts = np.asarray(episode_start, dtype=bool).reshape(self.n_copies, n).any(axis=1)
        for b in np.flatnonzero(starts | np.array([p is None for p in self.plans])).tolist():
            old = self.plans[b]
            if old is not None and self.t[b] > 0:
                self.finished.append(old)
            self.plans[b] = plan_copy(pos[b * n : (b + 1) * n], goal[b * n : (b + 1) * n], self.config)
            self.t[b] = 0
        aim = np.empty_like(pos)
        for b, plan in enumerate(self.plans):
            assert plan is not None
            aim[b * n : (b + 1) * n] = plan.waypoints(int(self.t[b]) + 1)
        self.t += 1
        return _output(force_to_simplex(deadbeat_force(pos, vel, aim, self.config), self.config.alpha), self.config)

    def summary(self) -> dict[str, float]:
        """:return: mean over planned episodes of the plans' sum of costs, its lower bound and the agents left unplanned"""
        plans = [p for p in self.finished if p is not None] + [p for p in self.plans if p is not None]
        if not plans:
            return {}
        return {
            "plan_sum_of_costs": float(np.mean([p.sum_of_costs for p in plans])),
            "plan_lower_bound": float(np.mean([p.lower_bound for p in plans])),
            "plan_failures": float(np.mean([p.failures for p in plans])),
        }


#: Name -> policy, as the evaluator's ``--policy`` takes them. Entries with ``stateful = True`` are factories
#: ``(config, teams) -> callable(obs, episode_start)``; the others are ``(config, obs, teams) -> actions``.
REFERENCE_POLICIES: dict[str, Callable[..., Any]] = {
    "straight_line": straight_line_policy,
    "planner": GridPlannerPolicy,
}
