"""The defense-and-attack game (SPEC 3.2): every [C] choice is a field of ``DefenseAttackConfig``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from gymnasium import spaces

from envs.core.actions import agent_action_space
from envs.core.physics import ParticlePhysics


@dataclass(frozen=True)
class DefenseAttackConfig:
    """
    :param n_attackers: attackers N
    :param n_defenders: defenders M
    :param attacker_policy: ``rule`` (scripted, straight at the zone at full speed) or ``learned`` (attackers are agents)
    :param lam: lambda of eq. (7) between the team term (eq. 8) and the own-distance term (eqs. 9-10) [C B6]
    :param max_cycles: episode length; the episode is truncated there [P Table 1]
    :param terminate_when_all_stopped: end the episode when no attacker is active [C B7]
    :param alpha: sensitivity of eq. (5) [C B2]
    :param damping: MPE velocity damping [C B1]
    :param dt: time step [P]
    :param field_size: half-width of the field [P]
    :param agent_radius: body radius [P]
    :param zone_radius: defense zone radius, centred at the origin [P]
    :param attacker_spawn_min: attackers start farther than this from the zone centre [P]
    :param defender_spawn_max: defenders start closer than this [P]
    :param attacker_max_speed: [P]
    :param defender_max_speed: [P]
    :param hit_radius: an attacker this close to the centre hits the zone (default zone + agent radius) [C B3]
    :param capture_radius: a defender this close captures an attacker (default two radii) [C B3]
    :param nearest_over: attackers the own-distance term looks at: ``active`` [C B8] or ``all`` (eq. 10 literally)
    :param event_bonus: added to every defender's reward per capture, subtracted per hit (0: the paper's reward)
    :param attacker_event_bonus: learned attackers only: added to an attacker's reward when it hits the zone,
        subtracted when it is captured (0: eq. 6 alone); the mirror of ``event_bonus``, reported apart from MAR
    :param attacker_shaping_gamma: learned attackers only: when > 0, potential-based shaping (Ng, Harada & Russell
        1999) ``gamma * Phi(s') - Phi(s)`` with ``Phi = -|p| / (1 - gamma)`` is added to eq. (6), so that an
        attacker's reward becomes its progress towards the zone, ``(|p| - |p'|) / (1 - gamma)``; for a learner with
        the same ``gamma`` the optimal policies stay those of eq. (6), but the state-only part of the values, which
        swamps the one-step effect of an action, is gone; reported apart from MAR (0: eq. 6 alone)
    :param time_in_obs: append t / max_cycles to every observation
    :param attacker_order: how a defender's observation lists the attackers: ``index`` (Appendix A) or ``threat``
        (active attackers nearest the zone first, stopped ones last), which makes the slot of the most urgent
        attacker the same in every state
    :param status_in_obs: append one flag per attacker (1 active, 0 hit or captured), in the order the observation
        lists them (a stopped attacker is otherwise told apart from an active one only by its zero velocity)
    :param action_type: ``simplex`` (Box(0, 1, (5,)) [left, right, up, down, stop]) or ``discrete`` (Discrete(5))
    """

    n_attackers: int = 2
    n_defenders: int = 2
    attacker_policy: Literal["rule", "learned"] = "rule"
    lam: float = 0.5
    max_cycles: int = 40
    terminate_when_all_stopped: bool = False
    alpha: float = 5.0
    damping: float = 0.25
    dt: float = 0.1
    field_size: float = 1.0
    agent_radius: float = 0.08
    zone_radius: float = 0.1
    attacker_spawn_min: float = 0.9
    defender_spawn_max: float = 0.4
    attacker_max_speed: float = 0.4
    defender_max_speed: float = 1.0
    hit_radius: float | None = None
    capture_radius: float | None = None
    nearest_over: Literal["active", "all"] = "active"
    event_bonus: float = 0.0
    attacker_event_bonus: float = 0.0
    attacker_shaping_gamma: float = 0.0
    time_in_obs: bool = False
    attacker_order: Literal["index", "threat"] = "index"
    status_in_obs: bool = False
    action_type: Literal["simplex", "discrete"] = "simplex"
    physics: ParticlePhysics = field(init=False)
    #: Options that discount a potential-based shaping: option -> (the team whose learner's gamma it must be, the
    #: option that turns the shaping on; None: a non-zero discount does). Read by sb3_marl.common.shaping_discount.
    SHAPING_DISCOUNTS: ClassVar[dict[str, tuple[str | None, str | None]]] = {"attacker_shaping_gamma": ("attacker", None)}

    def __post_init__(self) -> None:
        checks = {
            "attacker_policy": (self.attacker_policy, ("rule", "learned")),
            "nearest_over": (self.nearest_over, ("active", "all")),
            "action_type": (self.action_type, ("simplex", "discrete")),
            "attacker_order": (self.attacker_order, ("index", "threat")),
        }
        for name, (value, allowed) in checks.items():
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        if self.n_attackers < 1 or self.n_defenders < 1:
            raise ValueError(f"need at least one attacker and one defender, got {self.n_attackers}v{self.n_defenders}")
        if self.max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1, got {self.max_cycles}")
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lam must be in [0, 1], got {self.lam}")
        if not 0.0 <= self.attacker_shaping_gamma < 1.0:
            raise ValueError(
                f"attacker_shaping_gamma must be in [0, 1) (the attackers' learner's gamma, 0 for none), got "
                f"{self.attacker_shaping_gamma}"
            )
        object.__setattr__(self, "physics", ParticlePhysics(dt=self.dt, damping=self.damping))

    @property
    def hit_distance(self) -> float:
        """Distance to the centre at which an attacker hits the zone."""
        return self.zone_radius + self.agent_radius if self.hit_radius is None else self.hit_radius

    @property
    def capture_distance(self) -> float:
        """Attacker-defender distance at which a capture happens."""
        return 2 * self.agent_radius if self.capture_radius is None else self.capture_radius

    @property
    def agents(self) -> list[str]:
        """Agent names: learned attackers first (the paper's observation order), then defenders."""
        attackers = [f"attacker_{i}" for i in range(self.n_attackers)] if self.attacker_policy == "learned" else []
        return attackers + [f"defender_{j}" for j in range(self.n_defenders)]

    @property
    def obs_dim(self) -> int:
        """4 (N + M), plus N status flags and one time feature when enabled."""
        return 4 * (self.n_attackers + self.n_defenders) + self.n_attackers * int(self.status_in_obs) + int(self.time_in_obs)

    def observation_space(self) -> spaces.Box:
        """:return: the observation space of every agent"""
        return spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)

    def action_space(self) -> spaces.Space:
        """:return: the action space of every agent"""
        return agent_action_space(self.action_type)
