"""
Static axis-aligned square obstacles (seed 000's shelves): circle-box contact, a no-tunnelling guard, range rays.

The contact force is MPE's soft contact (``envs.core.physics.contact_force``) with ``dist`` taken from the circle
centre to the closest point of the box (SPEC 0.2). The distance is signed: a centre inside a box has a negative
distance (minus its depth) and is pushed out through the nearest face, so the force never vanishes at the face.
MPE moves a body up to 0.2 per step at full thrust, more than a thin shelf is wide; ``keep_out`` therefore puts a
centre that crossed into a box back on the face it entered through and zeroes its normal velocity (the walls'
``clamp_to_walls`` rule), so bodies cannot pass through shelves between two contact checks.
"""

from __future__ import annotations

import numpy as np

from envs.core.physics import ParticlePhysics, contact_force


def box_signed_distance(pos: np.ndarray, centres: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Signed distance from points to square boxes and the outward unit normal at the closest boundary point.

    :param pos: points ``(..., 2)``
    :param centres: box centres ``(S, 2)``
    :param half: half the box side
    :return: signed distances ``(..., S)`` (negative inside) and normals ``(..., S, 2)``
    """
    rel = pos[..., None, :] - centres  # (..., S, 2)
    q = np.abs(rel) - half
    outside = np.maximum(q, 0.0)
    out_dist = np.sqrt(np.einsum("...i,...i->...", outside, outside))
    inside = np.minimum(q.max(axis=-1), 0.0)
    signed = out_dist + inside
    sign = np.where(rel >= 0, 1.0, -1.0)
    # Outside: along (centre - closest point); inside: along the axis of the nearest face.
    normal = outside * sign
    face_axis = q.argmax(axis=-1)
    is_inside = out_dist <= 0.0
    if is_inside.any():
        inner = np.zeros_like(normal)
        np.put_along_axis(inner, face_axis[..., None], 1.0, axis=-1)
        normal = np.where(is_inside[..., None], inner * sign, normal)
    norm = np.sqrt(np.einsum("...i,...i->...", normal, normal))
    return signed, normal / np.maximum(norm, 1e-12)[..., None]


def box_contact_force(
    pos: np.ndarray,
    centres: np.ndarray,
    half: float,
    radius: float,
    physics: ParticlePhysics,
    geometry: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """
    MPE soft contact of circles with static boxes (only the circles move).

    :param pos: circle centres ``(..., 2)``
    :param centres: box centres ``(S, 2)``
    :param half: half the box side
    :param radius: circle radius
    :param physics: contact constants
    :param geometry: ``box_signed_distance(pos, centres, half)`` if already known
    :return: total force on each circle ``(..., 2)`` and the signed centre-box distances ``(..., S)``
    """
    signed, normal = box_signed_distance(pos, centres, half) if geometry is None else geometry
    # contact_force(delta, dist, min_dist) = c * delta / dist * pen(dist - min_dist); with the unit normal as delta,
    # dist = 1 and min_dist = 1 - signed + radius it is c * normal * pen(signed - radius): MPE's formula on the
    # signed centre-box distance.
    ones = np.ones(signed.shape)
    force = contact_force(normal, ones, ones - signed + radius, physics)
    return force.sum(axis=-2), signed


def keep_out(prev: np.ndarray, pos: np.ndarray, vel: np.ndarray, centres: np.ndarray, half: float) -> np.ndarray:
    """
    Put centres that entered a box back on the face they crossed, zeroing the velocity normal to it (in place).

    :param prev: centres before the step ``(..., 2)`` (outside every box)
    :param pos: centres after the step ``(..., 2)``
    :param vel: velocities ``(..., 2)``
    :param centres: box centres ``(S, 2)``
    :param half: half the box side
    :return: mask ``(...)`` of the centres that were moved
    """
    rel = pos[..., None, :] - centres
    inside = (np.abs(rel) < half).all(axis=-1)  # (..., S)
    moved = inside.any(axis=-1)
    if not moved.any():
        return moved
    for idx in zip(*np.nonzero(inside), strict=True):
        *body, s = idx
        b = tuple(body)
        p0, p1, c = prev[b], pos[b], centres[s]
        # Slab method: the face crossed last on entry is the one on the axis with the latest entry time.
        entry = np.full(2, -np.inf)
        for axis in range(2):
            gap = abs(p0[axis] - c[axis]) - half
            step = abs(p1[axis] - p0[axis])
            if gap >= 0.0 and step > 0.0:
                entry[axis] = gap / step
        axis = int(np.argmax(entry)) if np.isfinite(entry).any() else int(np.argmax(np.abs(p1 - c) - half))
        side = 1.0 if (p0[axis] - c[axis]) >= 0.0 else -1.0
        pos[(*b, axis)] = c[axis] + side * half
        vel[(*b, axis)] = 0.0
    return moved


def ray_box_hits(origin: np.ndarray, dirs: np.ndarray, centres: np.ndarray, half: float) -> np.ndarray:
    """
    Distance along each ray to the first box it hits (``inf`` if none).

    :param origin: ray origins ``(..., 2)``
    :param dirs: unit directions ``(K, 2)``
    :param centres: box centres ``(S, 2)``
    :param half: half the box side
    :return: ``(..., K)``
    """
    if len(centres) == 0:
        return np.full((*origin.shape[:-1], len(dirs)), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs  # (K, 2), inf on zero components
        lo = (centres - half)[None] - origin[..., None, :]  # (..., S, 2)
        hi = (centres + half)[None] - origin[..., None, :]
        t1 = lo[..., None, :, :] * inv[:, None, :]  # (..., K, S, 2)
        t2 = hi[..., None, :, :] * inv[:, None, :]
        t1 = np.nan_to_num(t1, nan=-np.inf)
        t2 = np.nan_to_num(t2, nan=np.inf)
    near = np.minimum(t1, t2).max(axis=-1)
    far = np.maximum(t1, t2).min(axis=-1)
    hit = (near <= far) & (far >= 0.0)
    t = np.where(hit, np.maximum(near, 0.0), np.inf)
    return t.min(axis=-1)
