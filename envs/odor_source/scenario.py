"""
The odor-source-localization room of seed 001 (AVW-PPO, Li et al. 2025), batched in numpy over env copies.

One ``OdorSourceCore`` steps ``n_copies`` rooms with ``n_robots`` robots each; the PettingZoo env runs one copy, the
native VecEnv many. Every copy draws its random numbers (condition, source, starts, plume, sensor noise) from its
own generator, so both give identical episodes for identical seeds. Every [C] choice of SPEC 2.2-2.3 is a field of
``OdorSourceConfig`` (``config.py``), the room's size and the source and start regions included.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from envs.odor_source.config import (
    CONDITIONS,
    HEADINGS,
    N_HEADINGS,
    OBS_DIM,
    ROOM_HALF_WIDTH,
    ROOM_LENGTH,
    SOURCE_REGION,
    STANDARD_OBSTACLES,
    START_REGION,
    WIND_INDICES,
    OdorSourceConfig,
)
from envs.odor_source.plume import PuffPlume, inside_boxes
from envs.odor_source.plume_config import TURBULENCE

__all__ = [
    "CONDITIONS",
    "HEADINGS",
    "N_HEADINGS",
    "OBS_DIM",
    "ROOM_HALF_WIDTH",
    "ROOM_LENGTH",
    "SOURCE_REGION",
    "STANDARD_OBSTACLES",
    "START_REGION",
    "WIND_INDICES",
    "OdorSourceConfig",
    "OdorSourceCore",
    "summarize",
    "tilde",
]


def tilde(c: np.ndarray) -> np.ndarray:
    """``c~ = clip(log10(1 + c) / 3, 0, 1)``."""
    return np.clip(np.log10(1.0 + c) / 3.0, 0.0, 1.0)


class OdorSourceCore:
    """
    ``n_copies`` rooms stepped together.

    :param config: the task
    :param n_copies: number of copies
    """

    def __init__(self, config: OdorSourceConfig, n_copies: int = 1) -> None:
        self.config = config
        self.n_copies = n_copies
        b, r = n_copies, config.n_robots
        self.n_agents = r
        self.boxes = np.array(config.obstacle_boxes).reshape(-1, 4)
        uses_obstacles = any(o == "standard" for _, _, o in config.conditions)
        self.plume = PuffPlume(config.plume_config(), n_copies, config.obstacle_boxes if uses_obstacles else ())
        self.condition = np.zeros(b, dtype=np.int64)
        self.obstructed = np.zeros(b, dtype=bool)
        self.source = np.zeros((b, 2))
        self.pos = np.zeros((b, r, 2))
        self.start = np.zeros((b, r, 2))
        self.t = np.zeros(b, dtype=np.int64)
        self.d0 = np.zeros(b)
        self.distance = np.zeros((b, r))
        self.conc = np.zeros((b, r))
        self.c_tilde = np.zeros((b, r))
        self.dc_tilde = np.zeros((b, r))
        self.detected = np.zeros((b, r), dtype=bool)
        self.wind_reading = np.zeros((b, r, 2))
        self.since_detection = np.full((b, r), -1, dtype=np.int64)  # -1: never detected yet
        self.upwind_at_detection = np.zeros((b, r, 2))
        self.prev_action = np.full((b, r), -1, dtype=np.int64)
        self.collision = np.zeros((b, r), dtype=bool)
        self.collisions = np.zeros(b, dtype=np.int64)
        self.success = np.zeros(b, dtype=bool)
        self._rngs: list[np.random.Generator] = [np.random.default_rng(0) for _ in range(b)]

    # ----------------------------------------------------------------------------------------------- reset
    def reset(self, copies: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """
        New episodes: condition (``mixed``), source and starts (uniform, clear of obstacles, ``d0 >= min_start_distance``,
        inside ``start_cone`` if set), plume warm-up, first sensor readings.

        :param copies: indices of the copies to reset
        :param rngs: one generator per copy index (indexed by copy); kept for the steps
        """
        c = self.config
        copies = np.asarray(copies, dtype=np.int64)
        self._rngs = rngs
        conditions = c.conditions
        for b in copies.tolist():
            rng = rngs[b]
            k = int(rng.integers(len(conditions))) if len(conditions) > 1 else 0
            self.condition[b] = k
            self.obstructed[b] = conditions[k][2] == "standard"
            self.source[b], self.pos[b] = self._spawn(rng, bool(self.obstructed[b]))
        turbulence = [TURBULENCE[conditions[k][0]] for k in self.condition[copies].tolist()]
        speeds = np.array([conditions[k][1] for k in self.condition[copies].tolist()])
        self.plume.set_condition(copies, speeds, turbulence, self.obstructed[copies])
        self.plume.reset(copies, self.source[copies], rngs)
        self.start[copies] = self.pos[copies]
        self.t[copies] = 0
        self.distance[copies] = np.linalg.norm(self.pos[copies] - self.source[copies, None], axis=-1)
        self.d0[copies] = self.distance[copies].min(axis=1)
        self.since_detection[copies] = -1
        self.upwind_at_detection[copies] = 0.0
        self.prev_action[copies] = -1
        self.collision[copies] = False
        self.collisions[copies] = 0
        self.success[copies] = False
        self._sense(copies)
        self.dc_tilde[copies] = 0.0

    def _spawn(self, rng: np.random.Generator, obstructed: bool) -> tuple[np.ndarray, np.ndarray]:
        """Source and robot starts by rejection sampling (SPEC 2.3)."""
        c = self.config
        boxes = self.boxes if obstructed else self.boxes[:0]
        (sx0, sx1), (sy0, sy1) = c.source_region
        (rx0, rx1), (ry0, ry1) = c.start_region
        while True:
            source = rng.uniform((sx0, sy0), (sx1, sy1))
            if not inside_boxes(source, boxes, c.spawn_margin):
                break
        robots = np.zeros((c.n_robots, 2))
        cone = math.tan(math.radians(c.start_cone)) if c.start_cone is not None else None
        for i in range(c.n_robots):
            while True:
                p = rng.uniform((rx0, ry0), (rx1, ry1))
                if np.linalg.norm(p - source) >= c.min_start_distance and not inside_boxes(
                    p, boxes, c.spawn_margin + c.robot_radius
                ):
                    if cone is None or abs(p[1] - source[1]) <= cone * (p[0] - source[0]):
                        robots[i] = p
                        break
        return source, robots

    # ------------------------------------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        One decision of every copy: move (cancelled on contact), plume advance, sensing, rewards (SPEC 2.3,
        without the wind-guided term, which belongs to the algorithm).

        :param actions: ``(n_copies, n_robots)`` headings in ``0..7``
        :return: rewards ``(n_copies, n_robots)``, terminated ``(n_copies,)``, truncated ``(n_copies,)``
        """
        c = self.config
        actions = np.asarray(actions, dtype=np.int64).reshape(self.n_copies, c.n_robots)
        if actions.min() < 0 or actions.max() >= N_HEADINGS:
            raise ValueError(f"actions must be headings in 0..{N_HEADINGS - 1}, got {actions.tolist()}")
        proposed = self.pos + c.step_length * HEADINGS[actions]
        blocked = ~self._free(proposed)
        self.pos = np.where(blocked[..., None], self.pos, proposed)
        self.collision = blocked
        self.collisions += blocked.sum(axis=1)
        self.prev_action = actions.copy()  # reset() writes -1 into it: the caller's actions must not alias it
        self.plume.advance(self._rngs)
        previous_tilde = self.c_tilde.copy()
        previous_distance = self.distance
        everyone = np.arange(self.n_copies)
        self._sense(everyone)
        self.dc_tilde = self.c_tilde - previous_tilde
        self.distance = np.linalg.norm(self.pos - self.source[:, None], axis=-1)
        self.t += 1
        found: np.ndarray = np.asarray((self.distance <= c.found_radius).any(axis=1))
        self.success = found.copy()  # reset() clears it in place: the returned flags must not alias it
        if c.reward_mode == "distance":
            shaping = (previous_distance - self.distance) / c.step_length
        else:
            shaping = c.odor_coef * self.dc_tilde
        rewards = -c.time_penalty + shaping - c.collision_penalty * blocked + c.success_bonus * found[:, None]
        truncated = (self.t >= c.max_cycles) & ~found
        return rewards.astype(np.float32), found, truncated

    def _free(self, points: np.ndarray) -> np.ndarray:
        """:return: ``(B, R)`` whether a robot centred at each point touches no wall or obstacle"""
        c = self.config
        rad = c.robot_radius
        x, y = points[..., 0], points[..., 1]
        free = (x >= rad) & (x <= c.room_length - rad) & (np.abs(y) <= c.room_half_width - rad)
        rows = np.flatnonzero(self.obstructed)
        if len(rows):
            free[rows] &= ~inside_boxes(points[rows], self.boxes, rad)
        return free

    def _sense(self, copies: np.ndarray) -> None:
        """Concentration, detection and anemometer readings of ``copies`` (each copy's noise from its generator)."""
        c = self.config
        r = c.n_robots
        conc = self.plume.concentration(self.pos)[copies]
        wind = self.plume.wind(self.pos)[copies]
        eps = np.zeros((len(copies), r))
        gust = np.zeros((len(copies), r, 2))
        for i, b in enumerate(copies.tolist()):
            eps[i] = self._rngs[b].standard_normal(r)
            gust[i] = self._rngs[b].standard_normal((r, 2))
        self.conc[copies] = np.maximum(conc * (1.0 + c.concentration_noise * eps), 0.0)
        self.c_tilde[copies] = tilde(self.conc[copies])
        detected = self.conc[copies] >= c.detection_threshold
        self.detected[copies] = detected
        reading = wind + c.anemometer_noise * gust
        self.wind_reading[copies] = reading
        since = self.since_detection[copies]
        since = np.where(detected, 0, np.where(since >= 0, since + 1, -1))
        self.since_detection[copies] = since
        norm = np.linalg.norm(reading, axis=-1, keepdims=True)
        upwind = -reading / np.maximum(norm, 1e-9)
        self.upwind_at_detection[copies] = np.where(detected[..., None], upwind, self.upwind_at_detection[copies])

    # ---------------------------------------------------------------------------------------- observations
    def ranges(self) -> np.ndarray:
        """:return: ``(B, R, 8)`` distance from each robot's centre to the nearest wall or obstacle per heading (m)"""
        length, half_width = self.config.room_length, self.config.room_half_width
        p = self.pos[:, :, None, :]  # (B, R, 1, 2)
        d = HEADINGS  # (8, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(np.abs(d) > 1e-12, 1.0 / np.where(np.abs(d) > 1e-12, d, 1.0), np.inf)
            tx = np.where(d[:, 0] > 0, (length - p[..., 0]) * inv[:, 0], np.where(d[:, 0] < 0, -p[..., 0] * inv[:, 0], np.inf))
            ty = np.where(
                d[:, 1] > 0,
                (half_width - p[..., 1]) * inv[:, 1],
                np.where(d[:, 1] < 0, (-half_width - p[..., 1]) * inv[:, 1], np.inf),
            )
            out = np.minimum(tx, ty)
            rows = np.flatnonzero(self.obstructed)
            if len(rows):
                q = p[rows][..., None, :]  # (b, R, 1, 1, 2)
                lo = np.stack([self.boxes[:, 0], self.boxes[:, 2]], axis=1)  # (K, 2)
                hi = np.stack([self.boxes[:, 1], self.boxes[:, 3]], axis=1)
                big = 1e12
                safe = np.where(np.isinf(inv), big, inv)[:, None, :]  # (8, 1, 2)
                t1, t2 = (lo - q) * safe, (hi - q) * safe
                parallel = np.isinf(inv)[:, None, :]
                inside_slab = (q >= lo) & (q <= hi)
                t_lo = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2))
                t_hi = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2))
                near, far = t_lo.max(axis=-1), t_hi.min(axis=-1)  # (b, R, 8, K)
                hit = (far >= near) & (near >= 0)
                box_range = np.where(hit, near, np.inf).min(axis=-1)
                out[rows] = np.minimum(out[rows], box_range)
        return out

    def observations(self) -> np.ndarray:
        """:return: ``(n_copies, n_robots, 27)`` float32 (SPEC 2.3)"""
        c = self.config
        b, r = self.n_copies, c.n_robots
        obs = np.zeros((b, r, OBS_DIM))
        half_length, half_width = 0.5 * c.room_length, c.room_half_width  # 5 m and 3 m in SPEC 2.3's room
        if c.observation == "standard":
            obs[..., 0] = self.pos[..., 0] / half_length - 1.0
            obs[..., 1] = self.pos[..., 1] / half_width
        else:
            obs[..., 0] = (self.pos[..., 0] - self.start[..., 0]) / half_length
            obs[..., 1] = (self.pos[..., 1] - self.start[..., 1]) / half_width
        obs[..., 2] = self.c_tilde
        obs[..., 3] = self.detected
        obs[..., 4] = self.dc_tilde
        if c.wind_obs:
            norm = np.linalg.norm(self.wind_reading, axis=-1)
            obs[..., 5:7] = self.wind_reading / np.maximum(norm, 1e-9)[..., None]
            obs[..., 7] = np.minimum(norm, 2.0)
            obs[..., 9:11] = self.upwind_at_detection
        obs[..., 8] = np.where(self.since_detection >= 0, np.minimum(self.since_detection / 50.0, 1.0), 1.0)
        obs[..., 11:19] = np.minimum(1.0, self.ranges() / c.range_max)
        moved = self.prev_action >= 0
        if moved.any():
            bi, ri = np.nonzero(moved)
            obs[bi, ri, 19 + self.prev_action[bi, ri]] = 1.0
        return obs.astype(np.float32)

    # --------------------------------------------------------------------------------------- infos, metrics
    def agent_infos(self) -> list[list[dict[str, Any]]]:
        """
        :return: per copy, per robot: the anemometer reading ``wind`` (m/s), ``detected``, ``distance`` to the source,
            the copy's ``LB``, the ``heading`` (rad) and ``action`` of the last move (``-1`` / 0 at reset), ``collision``
            (that move was cancelled), the ``concentration`` and the condition name
        """
        names = [_condition_name(*k) for k in self.config.conditions]
        lb = self.config.lower_bound(self.d0).tolist()
        wind = self.wind_reading.tolist()
        detected = self.detected.tolist()
        distance = self.distance.tolist()
        action = self.prev_action.tolist()
        collision = self.collision.tolist()
        conc = self.conc.tolist()
        out = []
        for b in range(self.n_copies):
            name = names[int(self.condition[b])]
            row = []
            for i in range(self.config.n_robots):
                a = action[b][i]
                row.append(
                    {
                        "wind": wind[b][i],
                        "detected": detected[b][i],
                        "distance": distance[b][i],
                        "LB": lb[b],
                        "heading": a * math.pi / 4 if a >= 0 else 0.0,
                        "action": a,
                        "collision": collision[b][i],
                        "concentration": conc[b][i],
                        "condition": name,
                    }
                )
            out.append(row)
        return out

    def copy_infos(self) -> list[list[dict[str, Any]]]:
        """:return: one info dict per robot of every copy (see :meth:`agent_infos`; the native VecEnv gives each slot
        its robot's dict)"""
        return self.agent_infos()

    def metrics(self, copies: np.ndarray) -> list[dict[str, Any]]:
        """
        End-of-episode metrics (SPEC 2.6): ``success``, ``steps``, ``LB``, ``efficiency`` (``LB / steps``, successes
        only), ``collisions``, ``d0``, ``search_time`` (s) and the condition.

        :param copies: copies whose episode ended
        :return: one dict per copy
        """
        c = self.config
        lb = c.lower_bound(self.d0[copies])
        out = []
        for k, b in enumerate(np.asarray(copies).tolist()):
            turbulence, speed, obstacles = c.conditions[int(self.condition[b])]
            steps = int(self.t[b])
            m: dict[str, Any] = {
                "success": float(self.success[b]),
                "steps": steps,
                "LB": int(lb[k]),
                "collisions": int(self.collisions[b]),
                "d0": float(self.d0[b]),
                "search_time": 0.5 * steps,
                "max_cycles": c.max_cycles,
                "condition": _condition_name(turbulence, speed, obstacles),
            }
            if self.success[b]:
                m["efficiency"] = int(lb[k]) / max(steps, 1)
            out.append(m)
        return out


def _condition_name(turbulence: str, speed: float, obstacles: str) -> str:
    return f"{turbulence}-U{speed:g}" + ("-obstacles" if obstacles == "standard" else "")


def summarize(metrics: list[dict[str, Any]]) -> dict[str, Any]:
    """
    The evaluation summary of SPEC 2.6 over finished episodes.

    :param metrics: the per-episode ``metrics`` dicts
    :return: ``SR``, ``ASS`` (mean steps of successes), ``ASS_all`` (failures counted as ``max_cycles``),
        ``efficiency`` (mean ``LB / steps`` of successes), ``collisions`` (per episode), ``episodes``; with several
        conditions also ``SR/<condition>`` and ``ASS/<condition>``
    """
    episodes = [m for m in metrics if "success" in m]
    if not episodes:
        return {"episodes": 0}
    success = np.array([m["success"] > 0 for m in episodes])
    steps = np.array([m["steps"] for m in episodes], dtype=float)
    cap = np.array([m.get("max_cycles", m["steps"]) for m in episodes], dtype=float)
    eff = [m["efficiency"] for m in episodes if m["success"] > 0]
    out: dict[str, Any] = {
        "SR": float(success.mean()),
        "ASS": float(steps[success].mean()) if success.any() else float("nan"),
        "ASS_all": float(np.where(success, steps, cap).mean()),
        "efficiency": float(np.mean(eff)) if eff else float("nan"),
        "collisions": float(np.mean([m["collisions"] for m in episodes])),
        "episodes": len(episodes),
    }
    names = sorted({m.get("condition", "") for m in episodes})
    if len(names) > 1:
        for name in names:
            mask = np.array([m.get("condition", "") == name for m in episodes])
            out[f"SR/{name}"] = float(success[mask].mean())
            out[f"ASS/{name}"] = float(steps[mask & success].mean()) if (mask & success).any() else float("nan")
    return out
