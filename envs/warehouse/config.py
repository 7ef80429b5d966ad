"""
The warehouse task (SPEC 1.2): every [C] choice is a field of ``WarehouseConfig``; the shelf layouts; which points
are clear of the shelves and walls.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from gymnasium import spaces

from envs.core.actions import agent_action_space
from envs.core.physics import ParticlePhysics
from envs.core.shelves import box_signed_distance

#: Shelf layouts of SPEC 1.2 A8: name -> (centres along one axis, side). Both cover 16 % of the [-1, 1]^2 floor.
LAYOUTS: dict[str, tuple[tuple[float, ...], float]] = {
    "none": ((), 0.0),
    "small": ((-0.45, 0.45), 0.40),
    "large": (tuple(np.linspace(-0.72, 0.72, 5).round(6).tolist()), 0.16),
}


@dataclass(frozen=True)
class WarehouseConfig:
    """
    :param n_agents: number of AGVs N (the paper: 5 or 10)
    :param layout: shelf layout ``none``, ``small`` (2x2 shelves) or ``large`` (5x5 shelves) [C A1, A8]
    :param max_cycles: episode length T; the episode is truncated there [C A5]
    :param world_half: half-width of the square floor, with hard walls at its edge [C A1, A7]
    :param agent_size: stated AGV extent (the paper: 0.15)
    :param target_size: stated target extent (the paper: 0.08)
    :param size_semantics: ``side`` (radius = half the stated size) or ``radius`` (radius = the stated size) [C A2]
    :param arrival_reward: the ``+2`` of eq. (1), paid while the AGV touches its target [C A3]
    :param arrival_bonus: ``per_step`` (every step in contact, eq. 1 as written) or ``once`` (the first contact) [C A3]
    :param reward_sharing: ``individual`` (each AGV its own r_i) or ``team`` (every AGV gets R = sum_i r_i, eq. 2) [C A6]
    :param collision_penalty: subtracted from an AGV's reward per AGV or shelf it touches in a step (0: the paper)
    :param obs_rays: range readings appended to the observation, at angles 360 k / obs_rays (0: none) [C 1.3]
    :param ray_range: maximum range of a reading; readings are the free distance from the AGV's body / ray_range
    :param agent_spawn_region: ``((x0, x1), (y0, y1))`` the AGVs start in (``None``: all free floor) [C A4]
    :param alpha: force per unit of action (sensitivity) [R]
    :param max_speed: speed cap of the AGVs (``None``: none, MPE's default) [R]
    :param damping: MPE velocity damping [R]
    :param dt: time step [R]
    :param contact_force: MPE contact stiffness [R]
    :param contact_margin: MPE contact softness [R]
    :param action_type: ``simplex`` (Box(0, 1, (5,)) [left, right, up, down, stop], renormalized) or ``discrete``
    :param geodesic_obs: append the free-floor route to the target's parking point (:func:`parking_point`: the
        target, or pushed clear of the shelves; ``envs.warehouse.geodesic``): the unit direction a shortest path
        leaves the AGV in and the geodesic distance / ``2 world_half`` (+3 dims; off: the paper)
    :param geodesic_shaping: add potential-based shaping ``gamma Phi(s') - Phi(s)``, ``Phi = -geodesic distance /
        shaping_scale`` (Ng, Harada & Russell 1999: the optimal policy is unchanged) to every AGV's reward (off: eq. 1)
    :param shaping_gamma: the LEARNER's discount factor, required with ``geodesic_shaping`` (the env cannot see the
        learner; pass the config's ``gamma``, e.g. 0.95 for zoo_configs' Warehouse blocks)
    :param shaping_scale: distance per unit of potential (0.2: one step at full speed along an axis)
    :param distance_to: the point eq. (1)'s distance term ``-|p_i - g_i|`` measures from: ``target`` (the paper) or
        ``parking_point`` (:func:`parking_point`, where an AGV touches its target with its body clear of the shelves).
        The arrival bonus, ``D_ep`` and every metric still measure to the target.
    :param arrival_speed: pay eq. (1)'s ``+2`` only while the AGV touches its target at this speed or less (world
        units per second; full thrust along an axis reaches ``alpha dt / damping`` = 2.0); ``None``: at any speed
        (the paper)
    """

    n_agents: int = 5
    layout: Literal["none", "small", "large"] = "small"
    max_cycles: int = 25
    world_half: float = 1.0
    agent_size: float = 0.15
    target_size: float = 0.08
    size_semantics: Literal["side", "radius"] = "side"
    arrival_reward: float = 2.0
    arrival_bonus: Literal["per_step", "once"] = "per_step"
    reward_sharing: Literal["individual", "team"] = "individual"
    collision_penalty: float = 0.0
    obs_rays: int = 0
    ray_range: float = 0.5
    agent_spawn_region: tuple[tuple[float, float], tuple[float, float]] | None = None
    alpha: float = 5.0
    max_speed: float | None = None
    damping: float = 0.25
    dt: float = 0.1
    contact_force: float = 100.0
    contact_margin: float = 1e-3
    action_type: Literal["simplex", "discrete"] = "simplex"
    geodesic_obs: bool = False
    geodesic_shaping: bool = False
    shaping_gamma: float | None = None
    shaping_scale: float = 0.2
    distance_to: Literal["target", "parking_point"] = "target"
    arrival_speed: float | None = None
    physics: ParticlePhysics = field(init=False)
    #: Options that discount a potential-based shaping: option -> (the team whose learner's gamma it must be, None:
    #: every AGV's; the option that turns the shaping on). Read by sb3_marl.common.shaping_discount.
    SHAPING_DISCOUNTS: ClassVar[dict[str, tuple[str | None, str | None]]] = {"shaping_gamma": (None, "geodesic_shaping")}

    def __post_init__(self) -> None:
        checks = {
            "layout": (self.layout, tuple(LAYOUTS)),
            "size_semantics": (self.size_semantics, ("side", "radius")),
            "arrival_bonus": (self.arrival_bonus, ("per_step", "once")),
            "reward_sharing": (self.reward_sharing, ("individual", "team")),
            "action_type": (self.action_type, ("simplex", "discrete")),
            "distance_to": (self.distance_to, ("target", "parking_point")),
        }
        for name, (value, allowed) in checks.items():
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        if self.n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {self.n_agents}")
        if self.max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1, got {self.max_cycles}")
        if self.obs_rays < 0 or self.ray_range <= 0:
            raise ValueError(f"obs_rays must be >= 0 and ray_range > 0, got {self.obs_rays} and {self.ray_range}")
        for name in ("geodesic_obs", "geodesic_shaping"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        gamma = self.shaping_gamma
        if gamma is not None and (isinstance(gamma, bool) or not isinstance(gamma, (int, float))):
            raise ValueError(f"shaping_gamma must be a number (the learner's gamma), got {gamma!r}")
        if self.geodesic_shaping and (gamma is None or not 0.0 < gamma <= 1.0):
            raise ValueError(
                f"geodesic_shaping needs shaping_gamma in (0, 1], the learner's gamma (e.g. shaping_gamma:0.95), "
                f"got {self.shaping_gamma}"
            )
        speed = self.arrival_speed
        if speed is not None and (isinstance(speed, bool) or not isinstance(speed, (int, float)) or not speed > 0):
            raise ValueError(f"arrival_speed must be a speed > 0 (or null: any speed), got {speed!r}")
        if self.shaping_scale <= 0:
            raise ValueError(f"shaping_scale must be > 0, got {self.shaping_scale}")
        if self.agent_spawn_region is not None:
            region = tuple(tuple(float(v) for v in axis) for axis in self.agent_spawn_region)
            if len(region) != 2 or any(len(axis) != 2 or axis[0] >= axis[1] for axis in region):
                raise ValueError(f"agent_spawn_region must be ((x0, x1), (y0, y1)) with x0 < x1, y0 < y1, got {region}")
            object.__setattr__(self, "agent_spawn_region", region)
        physics = ParticlePhysics(
            dt=self.dt, damping=self.damping, contact_force=self.contact_force, contact_margin=self.contact_margin
        )
        object.__setattr__(self, "physics", physics)

    # ------------------------------------------------------------------------------------------ geometry
    @property
    def agent_radius(self) -> float:
        """AGV body radius r_a (0.075 with the default ``side`` semantics)."""
        return self.agent_size / 2 if self.size_semantics == "side" else self.agent_size

    @property
    def target_radius(self) -> float:
        """Target radius r_g (0.04 with the default ``side`` semantics)."""
        return self.target_size / 2 if self.size_semantics == "side" else self.target_size

    @property
    def arrival_distance(self) -> float:
        """Centre distance at which an AGV touches its target: r_a + r_g [C A3]."""
        return self.agent_radius + self.target_radius

    @property
    def shelf_half(self) -> float:
        """Half the shelf side (0 without shelves)."""
        return LAYOUTS[self.layout][1] / 2

    @property
    def shelf_centres(self) -> np.ndarray:
        """``(S, 2)`` shelf centres (row-major over the grid; ``(0, 2)`` without shelves)."""
        axis = np.asarray(LAYOUTS[self.layout][0], dtype=np.float64)
        xs, ys = np.meshgrid(axis, axis, indexing="xy")
        return np.stack([xs.ravel(), ys.ravel()], axis=-1).reshape(-1, 2)

    @property
    def terminal_speed(self) -> float:
        """Distance per step at full thrust along an axis, ``alpha dt^2 / damping`` (0.2) [SPEC 0.2]."""
        return self.alpha * self.dt * self.dt / self.damping

    # --------------------------------------------------------------------------------------------- spaces
    @property
    def agents(self) -> list[str]:
        """Agent names ``agv_0 .. agv_{N-1}``; target i belongs to AGV i."""
        return [f"agv_{i}" for i in range(self.n_agents)]

    @property
    def obs_dim(self) -> int:
        """2N + 4 (14 for N = 5, 24 for N = 10), plus the range readings, plus 3 with ``geodesic_obs``."""
        return 2 * self.n_agents + 4 + self.obs_rays + 3 * self.geodesic_obs

    def observation_space(self) -> spaces.Box:
        """:return: the observation space of every agent"""
        return spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)

    def action_space(self) -> spaces.Space:
        """:return: the action space of every agent"""
        return agent_action_space(self.action_type)


def free_of_shelves(points: np.ndarray, config: WarehouseConfig, clearance: float) -> np.ndarray:
    """
    :param points: ``(..., 2)``
    :param config: the layout
    :param clearance: required distance from every shelf and wall
    :return: mask ``(...)`` of the points at least ``clearance`` from every shelf and inside the walls by as much
    """
    inside = (np.abs(points) <= config.world_half - clearance).all(axis=-1)
    centres = config.shelf_centres
    if len(centres) == 0:
        return np.asarray(inside)
    signed, _ = box_signed_distance(points, centres, config.shelf_half)
    return np.asarray(inside & (signed.min(axis=-1) >= clearance))


#: Clearance from the shelves of the point where an AGV parks next to its target.
PARK_CLEARANCE = 0.01


def parking_point(goal: np.ndarray, config: WarehouseConfig) -> np.ndarray:
    """
    Where an AGV parks to touch its target: the target itself, or, if the AGV would overlap a shelf there, the
    target pushed out of the shelves until the body is clear (still within ``r_a + r_g`` of the target).

    :param goal: ``(K, 2)`` targets
    :param config: the task
    :return: ``(K, 2)``
    """
    if len(config.shelf_centres) == 0:
        return goal
    signed, normal = box_signed_distance(goal, config.shelf_centres, config.shelf_half)
    gap = np.maximum(config.agent_radius + PARK_CLEARANCE - signed, 0.0)
    return goal + (normal * gap[..., None]).sum(axis=1)
