"""
The smart-warehouse AGV navigation task of seed 000, batched in numpy over env copies.

One ``WarehouseCore`` steps ``n_copies`` warehouses at once; the PettingZoo env runs one copy, the native VecEnv many.
Every copy draws its random numbers from its own generator, so both give identical episodes for identical seeds.
N AGVs (MPE particles, SPEC 0.2) each drive to their own target among static square shelves inside hard walls.
Equation numbers refer to the paper; [C] choices are SPEC 1.2's, each a field of ``WarehouseConfig``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.core.actions import STOP, discrete_to_simplex, simplex_to_force
from envs.core.physics import clamp_to_walls, contact_force
from envs.core.shelves import box_contact_force, box_signed_distance, keep_out, ray_box_hits
from envs.warehouse.config import WarehouseConfig, parking_point
from envs.warehouse.geodesic import GeodesicField
from envs.warehouse.spawning import spawn


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


class WarehouseCore:
    """
    ``n_copies`` warehouses stepped together.

    :param config: the task
    :param n_copies: number of copies
    """

    def __init__(self, config: WarehouseConfig, n_copies: int = 1) -> None:
        self.config = config
        self.n_copies = n_copies
        n = config.n_agents
        self.n_agents = n
        self.shelves = config.shelf_centres
        self.half = config.shelf_half
        b = n_copies
        self.pos = np.zeros((b, n, 2))
        self.vel = np.zeros((b, n, 2))
        self.goal = np.zeros((b, n, 2))
        self.start = np.zeros((b, n, 2))
        self.t = np.zeros(b, dtype=np.int64)
        # Episode statistics for the metrics (SPEC 1.6).
        self.return_sum = np.zeros((b, n))
        self.distance_sum = np.zeros(b)
        self.path_length = np.zeros((b, n))
        self.collisions_agv = np.zeros(b, dtype=np.int64)
        self.collisions_shelf = np.zeros(b, dtype=np.int64)
        self.first_arrival = np.full((b, n), -1, dtype=np.int64)
        self.distance = np.zeros((b, n))
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.int64).reshape(n, n - 1)
        self._geometry: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        angles = 2 * np.pi * np.arange(config.obs_rays) / max(config.obs_rays, 1)
        self._ray_dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1).round(12)
        self.geodesic: Any = None  # GeodesicField, with geodesic_obs or geodesic_shaping
        if config.geodesic_obs or config.geodesic_shaping:
            self.geodesic = GeodesicField(config)
        self.fields = np.zeros((b, n, 0))  # per AGV, the distance field of its target (geodesic options only)
        self.potential = np.zeros((b, n))  # Phi of the current state (geodesic_shaping only)
        self.park = np.zeros((b, n, 2))  # per AGV, where it parks at its target (geodesic options, distance_to)
        self._uses_park = self.geodesic is not None or config.distance_to == "parking_point"
        self._route: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------------------------------------ reset
    def reset(self, copies: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """
        Start new episodes: AGVs and targets uniform over free floor (SPEC 1.3), at rest.

        :param copies: indices of the copies to reset
        :param rngs: one generator per copy index (indexed by copy)
        """
        for b in np.asarray(copies).tolist():
            self.pos[b], self.goal[b] = spawn(rngs[b], self.config)
        self.start[copies] = self.pos[copies]
        self.vel[copies] = 0.0
        self.t[copies] = 0
        self.return_sum[copies] = 0.0
        self.distance_sum[copies] = 0.0
        self.path_length[copies] = 0.0
        self.collisions_agv[copies] = 0
        self.collisions_shelf[copies] = 0
        self.first_arrival[copies] = -1
        self.distance[copies] = _norm(self.pos[copies] - self.goal[copies])
        self._geometry = None
        if self._uses_park:
            # Where the AGV parks to touch its target, clear of the shelves (the straight-line controller's aim too):
            # a target closer to a shelf than the AGV radius is not reachable by the centre.
            self.park[copies] = parking_point(self.goal[copies].reshape(-1, 2), self.config).reshape(-1, self.n_agents, 2)
        if self.geodesic is not None:
            if self.fields.shape[-1] == 0:
                self.fields = np.zeros((self.n_copies, self.n_agents, self.geodesic.grid.size**2))
            self.fields[copies] = self.geodesic.fields(self.park[copies])
            self._route = None
            self.potential[copies] = self.potentials()[copies]

    def route(self) -> tuple[np.ndarray, np.ndarray]:
        """:return: geodesic distances ``(n_copies, n_agents)`` and directions ``(n_copies, n_agents, 2)`` to the parking
        targets now (computed once per state: the shaping and the observation share them)"""
        key = np.concatenate([self.pos, self.goal], axis=-1)
        if self._route is None or not np.array_equal(self._route[0], key):
            self._route = (key, *self.geodesic.query(self.fields, self.pos, self.park))
        return self._route[1], self._route[2]

    def potentials(self) -> np.ndarray:
        """:return: ``(n_copies, n_agents)`` the shaping potential ``Phi = -geodesic distance / shaping_scale`` now"""
        return np.asarray(-self.route()[0] / self.config.shaping_scale)

    # ------------------------------------------------------------------------------------------------- step
    def _as_simplex(self, actions: np.ndarray) -> np.ndarray:
        if self.config.action_type == "discrete":
            return discrete_to_simplex(actions)
        # Any non-negative vector is read as a probability vector (SPEC 1.3); all zeros is "stop".
        simplex = np.clip(np.asarray(actions, dtype=np.float64), 0.0, None)
        total = simplex.sum(axis=-1, keepdims=True)
        simplex = np.divide(simplex, total, out=np.zeros_like(simplex), where=total > 1e-12)
        simplex[..., STOP] += total[..., 0] <= 1e-12
        return simplex

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        One step of every copy: action and contact forces, MPE integration, shelves, walls, eq. (1) rewards.

        :param actions: ``(n_copies, n_agents, 5)`` simplex actions or ``(n_copies, n_agents)`` discrete ones
        :return: rewards ``(n_copies, n_agents)``, terminated ``(n_copies,)`` (never), truncated ``(n_copies,)``
        """
        c = self.config
        r = c.agent_radius
        force = simplex_to_force(self._as_simplex(actions), c.alpha)
        geometry = self._geometry if self._geometry is not None else self._measure()
        delta, pair_dist, signed, normal = geometry
        if self.n_agents > 1:  # AGV-AGV soft contact (MPE), on both bodies of every pair
            force += contact_force(delta, pair_dist, 2 * r, c.physics).sum(axis=2)
        if len(self.shelves):
            force += box_contact_force(self.pos, self.shelves, self.half, r, c.physics, (signed, normal))[0]
        prev = self.pos.copy()
        c.physics.integrate(self.pos, self.vel, force, c.max_speed)
        if len(self.shelves):
            keep_out(prev, self.pos, self.vel, self.shelves, self.half)
        clamp_to_walls(self.pos, self.vel, c.world_half - r)
        self.t += 1
        self.path_length += _norm(self.pos - prev)

        dist = _norm(self.pos - self.goal)
        self.distance = dist
        touching = dist <= c.arrival_distance
        new_arrival = touching & (self.first_arrival < 0)
        if new_arrival.any():
            self.first_arrival[new_arrival] = np.broadcast_to(self.t[:, None], new_arrival.shape)[new_arrival]
        paid = new_arrival if c.arrival_bonus == "once" else touching
        if c.arrival_speed is not None:  # the bonus for stopping on the target, not for crossing it
            paid = paid & (_norm(self.vel) <= c.arrival_speed)
        term = dist if c.distance_to == "target" else _norm(self.pos - self.park)
        rewards = -term + c.arrival_reward * paid  # eq. (1), its distance term to the target or its parking point
        if c.geodesic_shaping:  # potential-based: gamma Phi(s') - Phi(s)
            potential = self.potentials()
            rewards = rewards + float(c.shaping_gamma or 0.0) * potential - self.potential  # gamma is checked set
            self.potential = potential

        self._geometry = self._measure()  # the contacts of the next step see the same positions
        agv_hits, shelf_hits = self._contacts(self._geometry)
        self.collisions_agv += agv_hits.sum(axis=(1, 2)) // 2
        self.collisions_shelf += shelf_hits.sum(axis=1)
        if c.collision_penalty:
            rewards = rewards - c.collision_penalty * (agv_hits.sum(axis=2) + shelf_hits)
        if c.reward_sharing == "team":  # eq. (2)
            rewards = np.repeat(rewards.sum(axis=1, keepdims=True), self.n_agents, axis=1)
        self.return_sum += rewards
        self.distance_sum += dist.mean(axis=1)
        terminated = np.zeros(self.n_copies, dtype=bool)
        truncated: np.ndarray = self.t >= c.max_cycles
        return rewards.astype(np.float32), terminated, truncated

    def _measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:return: pair offsets ``p_a - p_b`` and distances, signed centre-shelf distances and normals at the
        current positions"""
        delta = self.pos[:, :, None, :] - self.pos[:, None, :, :]
        if len(self.shelves):
            signed, normal = box_signed_distance(self.pos, self.shelves, self.half)
        else:
            signed, normal = np.zeros((self.n_copies, self.n_agents, 0)), np.zeros((self.n_copies, self.n_agents, 0, 2))
        return delta, _norm(delta), signed, normal

    def _contacts(self, geometry: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """:return: AGV-AGV overlaps ``(B, N, N)`` (symmetric, MPE's ``dist < r_a + r_b``) and shelves touched per AGV
        ``(B, N)`` (centre-box distance ``< r_a``)"""
        r = self.config.agent_radius
        _, pair_dist, signed, _ = geometry
        agv = (pair_dist < 2 * r) & ~np.eye(self.n_agents, dtype=bool)
        return agv, (signed < r).sum(axis=-1)

    # ----------------------------------------------------------------------------------------- observations
    def observations(self) -> np.ndarray:
        """:return: ``(n_copies, n_agents, obs_dim)`` float32: own velocity, own position, own target offset, the
        other AGVs' offsets in index order (SPEC 1.3), then the range readings, then with ``geodesic_obs`` the
        geodesic direction (2) and distance / ``2 world_half`` (1)"""
        parts = [self.vel, self.pos, self.goal - self.pos]
        if self.n_agents > 1:
            others = self.pos[:, self._others, :] - self.pos[:, :, None, :]  # (B, N, N-1, 2)
            parts.append(others.reshape(self.n_copies, self.n_agents, -1))
        if self.config.obs_rays:
            parts.append(self.ranges())
        if self.config.geodesic_obs:
            dist, direction = self.route()
            parts += [direction, dist[..., None] / (2 * self.config.world_half)]
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def ranges(self) -> np.ndarray:
        """:return: ``(B, N, K)`` range readings in [0, 1]: free distance from the AGV's body to the nearest wall,
        shelf or other AGV along each ray, divided by ``ray_range`` (1: nothing in range)"""
        c = self.config
        r = c.agent_radius
        dirs = self._ray_dirs  # (K, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            walls = (np.sign(dirs) * c.world_half - self.pos[..., None, :]) / dirs  # (B, N, K, 2)
        walls = np.where(np.isfinite(walls) & (walls >= 0), walls, np.inf).min(axis=-1)
        hits = np.minimum(walls, ray_box_hits(self.pos, dirs, self.shelves, self.half))
        if self.n_agents > 1:
            rel = self.pos[:, self._others, :] - self.pos[:, :, None, :]  # (B, N, N-1, 2)
            along = np.einsum("bnjd,kd->bnjk", rel, dirs)
            c2 = np.einsum("bnjd,bnjd->bnj", rel, rel)[..., None] - r * r
            disc = along * along - c2
            t = along - np.sqrt(np.maximum(disc, 0.0))
            t = np.where(c2 <= 0, 0.0, t)  # overlapping bodies: distance 0
            t = np.where((disc >= 0) & ((t >= 0) | (c2 <= 0)), t, np.inf)
            hits = np.minimum(hits, t.min(axis=2))
        return np.clip(hits - r, 0.0, c.ray_range) / c.ray_range

    # ---------------------------------------------------------------------------------------- infos, metrics
    def copy_infos(self) -> list[dict[str, Any]]:
        """:return: per copy, the collision counts of the episode so far and how many AGVs touch their target now"""
        arrived = (self.distance <= self.config.arrival_distance).sum(axis=1).tolist()
        rows = zip(self.collisions_agv.tolist(), self.collisions_shelf.tolist(), arrived, strict=True)
        return [{"collisions_agv": a, "collisions_shelf": s, "arrived": k} for a, s, k in rows]

    def lower_bound_steps(self, copies: np.ndarray) -> np.ndarray:
        """
        Straight-line lower bound on each AGV's arrival step, ``ceil((|p0 - g| - r_a - r_g) / 0.2)`` (SPEC 1.6).

        :param copies: copy indices
        :return: ``(len(copies), N)``
        """
        c = self.config
        gap = _norm(self.start[copies] - self.goal[copies]) - c.arrival_distance
        return np.ceil(np.maximum(gap, 0.0) / c.terminal_speed - 1e-9)

    def metrics(self, copies: np.ndarray) -> list[dict[str, Any]]:
        """
        End-of-episode metrics (SPEC 1.6): per-agent reward R_bar and team reward, the paper's average distance to
        targets ``D_ep = sum_t mean_i |p_i - g_i|``, the final distance, the arrival rate at T, the mean first-arrival
        step (over AGVs that arrived), AGV-AGV pair and AGV-shelf contacts summed over steps, the mean path length,
        and the mean straight-line lower bound on the arrival step.

        :param copies: indices of the copies whose episode ended
        :return: one dict per copy
        """
        c = self.config
        returns = self.return_sum[copies]
        arrived_at_t = self.distance[copies] <= c.arrival_distance
        first = self.first_arrival[copies]
        ever = first >= 0
        columns: dict[str, list[Any]] = {
            "reward_per_agent": returns.mean(axis=1).tolist(),
            "reward_team": returns.sum(axis=1).tolist(),
            "D_ep": self.distance_sum[copies].tolist(),
            "final_distance": self.distance[copies].mean(axis=1).tolist(),
            "arrival_rate": arrived_at_t.mean(axis=1).tolist(),
            "arrived_ever_rate": ever.mean(axis=1).tolist(),
            "collisions_agv": self.collisions_agv[copies].tolist(),
            "collisions_shelf": self.collisions_shelf[copies].tolist(),
            "path_length": self.path_length[copies].mean(axis=1).tolist(),
            "lower_bound_steps": self.lower_bound_steps(copies).mean(axis=1).tolist(),
        }
        out = [dict(zip(columns, row, strict=True)) for row in zip(*columns.values(), strict=True)]
        for k, metrics in enumerate(out):
            if ever[k].any():
                metrics["first_arrival_step"] = float(first[k][ever[k]].mean())
        return out
