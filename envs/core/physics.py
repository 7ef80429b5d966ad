"""
MPE particle physics (openai/multiagent-particle-envs ``core.py``), batched in numpy over env copies.

Per step and movable entity (SPEC 0.2, the original MPE order, not MPE2's):
``v <- v (1 - damping)``; ``v <- v + F/m dt``; ``|v|`` capped at ``max_speed``; ``p <- p + v dt`` (new velocity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ParticlePhysics:
    """
    :param dt: time step
    :param damping: velocity damping per step
    :param mass: entity mass
    :param contact_force: contact stiffness (seed 000's shelves and AGVs)
    :param contact_margin: softness of the contact penalty
    """

    dt: float = 0.1
    damping: float = 0.25
    mass: float = 1.0
    contact_force: float = 100.0
    contact_margin: float = 1e-3

    def integrate(self, pos: np.ndarray, vel: np.ndarray, force: np.ndarray, max_speed: np.ndarray | float | None) -> None:
        """
        Advance positions and velocities in place by one step.

        :param pos: positions ``(..., 2)``
        :param vel: velocities ``(..., 2)``
        :param force: forces ``(..., 2)``
        :param max_speed: speed cap, broadcastable to ``pos.shape[:-1]`` (``None``: no cap)
        """
        vel *= 1.0 - self.damping
        vel += force * (self.dt / self.mass)
        if max_speed is not None:
            speed = np.sqrt(np.einsum("...i,...i->...", vel, vel))
            scale = np.minimum(1.0, np.asarray(max_speed) / np.maximum(speed, 1e-12))
            vel *= scale[..., None]
        pos += vel * self.dt


def clamp_to_walls(pos: np.ndarray, vel: np.ndarray, bound: float) -> None:
    """
    Keep positions in ``[-bound, bound]`` and zero the velocity component pushing through a wall (in place).

    :param pos: positions ``(..., 2)``
    :param vel: velocities ``(..., 2)``
    :param bound: half-width of the field minus the body radius
    """
    outside = np.abs(pos) > bound
    if outside.any():
        np.clip(pos, -bound, bound, out=pos)
        vel[outside] = 0.0


def contact_force(delta: np.ndarray, dist: np.ndarray, min_dist: np.ndarray | float, physics: ParticlePhysics) -> np.ndarray:
    """
    MPE's soft contact force on entity a from entity b: ``F = c * delta / dist * k * log(1 + exp(-(dist - min_dist) / k))``.

    :param delta: ``p_a - p_b`` (or centre minus the closest point of a box), shape ``(..., 2)``
    :param dist: ``|delta|``, shape ``(...)``
    :param min_dist: sum of radii (or the circle radius for a box)
    :param physics: constants
    :return: force on a ``(..., 2)`` (the force on b is its negative)
    """
    k = physics.contact_margin
    penetration = np.logaddexp(0.0, -(dist - min_dist) / k) * k
    return physics.contact_force * delta / np.maximum(dist, 1e-12)[..., None] * penetration[..., None]
