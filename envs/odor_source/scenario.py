"""
The odor-source-localization room of seed 001 (AVW-PPO, Li et al. 2025), batched in numpy over env copies.

One ``OdorSourceCore`` steps ``n_copies`` rooms with ``n_robots`` robots each; the PettingZoo env runs one copy, the
native VecEnv many. Every copy draws its random numbers (condition, source, starts, plume, sensor noise) from its
own generator, so both give identical episodes for identical seeds. Every [C] choice of SPEC 2.2-2.3 is a field of
``OdorSourceConfig``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from envs.odor_source.plume import TURBULENCE, PlumeConfig, PuffPlume, inside_boxes
from envs.odor_source.wind import Box

#: SPEC 2.3's ``obstacles=standard`` layout.
STANDARD_OBSTACLES: tuple[Box, ...] = ((3.0, 3.8, -1.8, -0.6), (4.5, 5.3, 0.4, 1.6), (6.5, 7.3, -0.9, 0.3))
#: The six evaluation conditions (turbulence, wind speed, obstacles) that ``mixed=True`` draws from, per episode.
CONDITIONS: tuple[tuple[str, float, str], ...] = (
    ("low", 0.5, "none"),
    ("medium", 0.5, "none"),
    ("high", 0.5, "none"),
    ("medium", 0.25, "standard"),
    ("medium", 0.5, "standard"),
    ("medium", 1.0, "standard"),
)
#: Observation size (SPEC 2.3).
OBS_DIM = 27
#: Observation indices of the wind blocks (zeroed with ``wind_obs=False``).
WIND_INDICES = (5, 6, 7, 9, 10)
N_HEADINGS = 8
#: Unit vectors of the 8 headings, k * 45 degrees counter-clockwise from +x (downwind).
HEADINGS = np.stack([np.cos(np.arange(N_HEADINGS) * np.pi / 4), np.sin(np.arange(N_HEADINGS) * np.pi / 4)], axis=1)
HEADINGS[np.abs(HEADINGS) < 1e-12] = 0.0  # exact zeros: the axis headings must not graze a wall at 1e-16


@dataclass(frozen=True)
class OdorSourceConfig:
    """
    :param n_robots: robots in the room (agents ``robot_0..``); the episode succeeds when any reaches the source
    :param turbulence: ``low``, ``medium`` or ``high`` (SPEC 2.2)
    :param wind_speed: mean inlet wind speed U (m/s)
    :param obstacles: ``none`` or ``standard`` (three boxes, SPEC 2.3)
    :param mixed: draw (turbulence, wind speed, obstacles) per episode from ``CONDITIONS`` (ignores the three above)
    :param reward_mode: ``distance`` (potential-based distance shaping, privileged) or ``odor_only`` (0.5 dc~)
    :param observation: ``standard`` (absolute position in 0-1) or ``egocentric`` (displacement from the start)
    :param wind_obs: keep the wind blocks of the observation (``False``: zeroed, the no-wind ablation)
    :param max_cycles: decisions before truncation
    :param step_length: move per decision (m)
    :param robot_radius: body radius for walls and obstacles (m)
    :param found_radius: success distance to the source (m)
    :param detection_threshold: detection ``h = 1[c >= threshold]`` (a.u.)
    :param concentration_noise: relative std of the concentration sensor
    :param anemometer_noise: std of each anemometer component (m/s)
    :param min_start_distance: least distance between the robots' starts and the source (m)
    :param spawn_margin: clearance of the source and the starts from the obstacles (m)
    :param time_penalty: paid every decision
    :param collision_penalty: paid per cancelled move
    :param success_bonus: paid to every robot at success
    :param odor_coef: weight of dc~ in ``odor_only`` mode
    :param range_max: range of the 8 distance sensors (m)
    :param warmup: plume time before the first observation (s)
    :param exact_plume: exact one-step plume update and warm-up where the mean wind is uniform (``False``: substeps)
    :param release_rate: puffs per second
    :param max_puffs: puffs alive at most per copy
    """

    n_robots: int = 1
    turbulence: Literal["low", "medium", "high"] = "medium"
    wind_speed: float = 0.5
    obstacles: Literal["none", "standard"] = "none"
    mixed: bool = False
    reward_mode: Literal["distance", "odor_only"] = "distance"
    observation: Literal["standard", "egocentric"] = "standard"
    wind_obs: bool = True
    max_cycles: int = 300
    step_length: float = 0.25
    robot_radius: float = 0.15
    found_radius: float = 0.5
    detection_threshold: float = 1.0
    concentration_noise: float = 0.1
    anemometer_noise: float = 0.02
    min_start_distance: float = 4.0
    spawn_margin: float = 0.2
    time_penalty: float = 0.05
    collision_penalty: float = 0.5
    success_bonus: float = 10.0
    odor_coef: float = 0.5
    range_max: float = 2.0
    warmup: float = 30.0
    exact_plume: bool = True
    release_rate: float = 10.0
    max_puffs: int = 2000

    def __post_init__(self) -> None:
        checks = {
            "turbulence": (self.turbulence, tuple(TURBULENCE)),
            "obstacles": (self.obstacles, ("none", "standard")),
            "reward_mode": (self.reward_mode, ("distance", "odor_only")),
            "observation": (self.observation, ("standard", "egocentric")),
        }
        for name, (value, allowed) in checks.items():
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        if self.n_robots < 1:
            raise ValueError(f"n_robots must be >= 1, got {self.n_robots}")
        if self.max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1, got {self.max_cycles}")
        if self.wind_speed <= 0:
            raise ValueError(f"wind_speed must be > 0 (the inlet blows along +x), got {self.wind_speed}")

    @property
    def agents(self) -> list[str]:
        """Agent names."""
        return [f"robot_{i}" for i in range(self.n_robots)]

    @property
    def conditions(self) -> tuple[tuple[str, float, str], ...]:
        """The conditions episodes are drawn from (one unless ``mixed``)."""
        return CONDITIONS if self.mixed else ((self.turbulence, self.wind_speed, self.obstacles),)

    def plume_config(self) -> PlumeConfig:
        """:return: the plume model"""
        return PlumeConfig(
            release_rate=self.release_rate, max_puffs=self.max_puffs, warmup=self.warmup, exact=self.exact_plume
        )

    def lower_bound(self, d0: np.ndarray) -> np.ndarray:
        """:return: ``LB = ceil((d0 - found_radius) / step_length)``, the fewest decisions to succeed (SPEC 2.6)"""
        return np.ceil((d0 - self.found_radius) / self.step_length - 1e-9).astype(np.int64)

    def observation_space(self) -> spaces.Box:
        """:return: every robot's observation space (27 values in [-2, 2])"""
        return spaces.Box(-2.0, 2.0, (OBS_DIM,), np.float32)

    def action_space(self) -> spaces.Discrete:
        """:return: every robot's action space: heading k * 45 degrees, k = 0 is +x (downwind)"""
        return spaces.Discrete(N_HEADINGS)


ROOM_LENGTH = 10.0
ROOM_HALF_WIDTH = 3.0
SOURCE_REGION = ((0.5, 2.5), (-2.0, 2.0))
START_REGION = ((6.0, 9.5), (-2.5, 2.5))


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
        self.boxes = np.array(STANDARD_OBSTACLES).reshape(-1, 4)
        uses_obstacles = any(o == "standard" for _, _, o in config.conditions)
        self.plume = PuffPlume(config.plume_config(), n_copies, STANDARD_OBSTACLES if uses_obstacles else ())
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
        New episodes: condition (``mixed``), source and starts (uniform, clear of obstacles, ``d0 >= 4 m``), plume
        warm-up, first sensor readings.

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
        (sx0, sx1), (sy0, sy1) = SOURCE_REGION
        (rx0, rx1), (ry0, ry1) = START_REGION
        while True:
            source = rng.uniform((sx0, sy0), (sx1, sy1))
            if not inside_boxes(source, boxes, c.spawn_margin):
                break
        robots = np.zeros((c.n_robots, 2))
        for i in range(c.n_robots):
            while True:
                p = rng.uniform((rx0, ry0), (rx1, ry1))
                if np.linalg.norm(p - source) >= c.min_start_distance and not inside_boxes(
                    p, boxes, c.spawn_margin + c.robot_radius
                ):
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
        rad = self.config.robot_radius
        x, y = points[..., 0], points[..., 1]
        free = (x >= rad) & (x <= ROOM_LENGTH - rad) & (np.abs(y) <= ROOM_HALF_WIDTH - rad)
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
        p = self.pos[:, :, None, :]  # (B, R, 1, 2)
        d = HEADINGS  # (8, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(np.abs(d) > 1e-12, 1.0 / np.where(np.abs(d) > 1e-12, d, 1.0), np.inf)
            tx = np.where(
                d[:, 0] > 0, (ROOM_LENGTH - p[..., 0]) * inv[:, 0], np.where(d[:, 0] < 0, -p[..., 0] * inv[:, 0], np.inf)
            )
            ty = np.where(
                d[:, 1] > 0,
                (ROOM_HALF_WIDTH - p[..., 1]) * inv[:, 1],
                np.where(d[:, 1] < 0, (-ROOM_HALF_WIDTH - p[..., 1]) * inv[:, 1], np.inf),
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
        if c.observation == "standard":
            obs[..., 0] = self.pos[..., 0] / 5.0 - 1.0
            obs[..., 1] = self.pos[..., 1] / 3.0
        else:
            obs[..., 0] = (self.pos[..., 0] - self.start[..., 0]) / 5.0
            obs[..., 1] = (self.pos[..., 1] - self.start[..., 1]) / 3.0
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
