"""
The task of the odor room (SPEC 2.2-2.3): every [C] choice is a field of ``OdorSourceConfig``, with the seed-001
room as the default; the ``OdorSource-Large-*`` ids are the same task with a larger room (see ``envs/registration.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from envs.odor_source.plume_config import TURBULENCE, PlumeConfig
from envs.odor_source.wind import Box

#: An axis-aligned region ``((x_min, x_max), (y_min, y_max))`` (m).
Region = tuple[tuple[float, float], tuple[float, float]]

#: SPEC 2.3's ``obstacles=standard`` layout (in the default room; other rooms stretch it, see ``obstacle_boxes``).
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

#: SPEC 2.2-2.3's room: x in [0, 10] m, y in [-3, 3] m, source and start regions.
ROOM_LENGTH = 10.0
ROOM_HALF_WIDTH = 3.0
SOURCE_REGION: Region = ((0.5, 2.5), (-2.0, 2.0))
START_REGION: Region = ((6.0, 9.5), (-2.5, 2.5))
#: Grid of the potential-flow solve (m): stretched obstacles are rounded to it.
OBSTACLE_GRID = 0.1


@dataclass(frozen=True)
class OdorSourceConfig:
    """
    :param n_robots: robots in the room (agents ``robot_0..``); the episode succeeds when any reaches the source
    :param turbulence: ``low``, ``medium`` or ``high`` (SPEC 2.2)
    :param wind_speed: mean inlet wind speed U (m/s)
    :param obstacles: ``none`` or ``standard`` (three boxes, SPEC 2.3; in a room other than 10 m x 6 m the layout is
        stretched with the room and rounded to 0.1 m, see ``obstacle_boxes``)
    :param mixed: draw (turbulence, wind speed, obstacles) per episode from ``CONDITIONS`` (ignores the three above)
    :param reward_mode: ``distance`` (potential-based distance shaping, privileged) or ``odor_only`` (0.5 dc~)
    :param observation: ``standard`` (absolute position in 0-1) or ``egocentric`` (displacement from the start)
    :param wind_obs: keep the wind blocks of the observation (``False``: zeroed, the no-wind ablation)
    :param max_cycles: decisions before truncation (the step limit)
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
    :param room_length: room length along the wind, inlet at x = 0, outlet at x = ``room_length`` (m)
    :param room_half_width: half the room width: y in [-``room_half_width``, ``room_half_width``] (m)
    :param source_region: ``((x_min, x_max), (y_min, y_max))`` where the source is drawn uniformly (m)
    :param start_region: ``((x_min, x_max), (y_min, y_max))`` where the robots' starts are drawn uniformly (m)
    :param start_cone: if set, every start lies downwind of the source inside the cone of this half-angle (degrees)
        around the mean wind, ``|y0 - y_s| <= tan(start_cone) (x0 - x_s)`` (``None``: anywhere in ``start_region``)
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
    room_length: float = ROOM_LENGTH
    room_half_width: float = ROOM_HALF_WIDTH
    source_region: Region = SOURCE_REGION
    start_region: Region = START_REGION
    start_cone: float | None = None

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
        if self.room_length <= 0 or self.room_half_width <= 0:
            raise ValueError(f"the room must have a positive size, got {self.room_length} x {2 * self.room_half_width} m")
        for name in ("source_region", "start_region"):  # lists (from YAML or JSON) become tuples: the config stays hashable
            object.__setattr__(self, name, _region(name, getattr(self, name), self.room_length, self.room_half_width))
        (sx0, sx1), (sy0, sy1) = self.source_region
        (rx0, rx1), (ry0, ry1) = self.start_region
        farthest = math.hypot(max(abs(rx1 - sx0), abs(sx1 - rx0)), max(abs(ry1 - sy0), abs(sy1 - ry0)))
        if farthest < self.min_start_distance:
            raise ValueError(
                f"no start in start_region is min_start_distance={self.min_start_distance} m from a source in "
                f"source_region (at most {farthest:.2f} m): move the regions apart or lower min_start_distance"
            )
        if self.start_cone is not None:
            # Every source needs starts in its cone: straight downwind of it, past min_start_distance, in start_region.
            if not 0.0 < self.start_cone < 90.0:
                raise ValueError(f"start_cone must be a half-angle in (0, 90) degrees or None, got {self.start_cone}")
            if rx1 - sx1 < self.min_start_distance or not ry0 <= sy0 < sy1 <= ry1:
                raise ValueError(
                    "with start_cone, start_region must reach min_start_distance downwind of every source and span "
                    f"source_region's y range; got source_region={self.source_region}, start_region={self.start_region}"
                )

    @property
    def agents(self) -> list[str]:
        """Agent names."""
        return [f"robot_{i}" for i in range(self.n_robots)]

    @property
    def conditions(self) -> tuple[tuple[str, float, str], ...]:
        """The conditions episodes are drawn from (one unless ``mixed``)."""
        return CONDITIONS if self.mixed else ((self.turbulence, self.wind_speed, self.obstacles),)

    @property
    def obstacle_boxes(self) -> tuple[Box, ...]:
        """The ``standard`` layout in this room: stretched by ``(room_length / 10, room_half_width / 3)`` and rounded
        to the 0.1 m grid of the potential-flow solve (the default room keeps SPEC 2.3's boxes exactly)."""
        if (self.room_length, self.room_half_width) == (ROOM_LENGTH, ROOM_HALF_WIDTH):
            return STANDARD_OBSTACLES
        sx, sy = self.room_length / ROOM_LENGTH, self.room_half_width / ROOM_HALF_WIDTH
        return tuple(
            (_on_grid(x0 * sx), _on_grid(x1 * sx), _on_grid(y0 * sy), _on_grid(y1 * sy))
            for x0, x1, y0, y1 in STANDARD_OBSTACLES
        )

    def plume_config(self) -> PlumeConfig:
        """:return: the plume model"""
        return PlumeConfig(
            release_rate=self.release_rate,
            max_puffs=self.max_puffs,
            warmup=self.warmup,
            exact=self.exact_plume,
            length=self.room_length,
            half_width=self.room_half_width,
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


def _on_grid(value: float) -> float:
    return round(round(value / OBSTACLE_GRID) * OBSTACLE_GRID, 10)


def _region(name: str, value: Any, length: float, half_width: float) -> Region:
    """:return: ``value`` as a region inside the room, or raise a ``ValueError`` naming ``name``"""
    try:
        (a0, a1), (b0, b1) = value
        region = ((float(a0), float(a1)), (float(b0), float(b1)))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be ((x_min, x_max), (y_min, y_max)) in m, got {value!r}") from None
    (x0, x1), (y0, y1) = region
    if not (0.0 <= x0 < x1 <= length and -half_width <= y0 < y1 <= half_width):
        raise ValueError(
            f"{name} must lie inside the room x in [0, {length:g}], y in [{-half_width:g}, {half_width:g}] m with "
            f"x_min < x_max and y_min < y_max, got {value!r}"
        )
    return region
