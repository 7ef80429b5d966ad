"""
Wind of the odor room (SPEC 2.2): a potential-flow mean field around obstacles plus a spatially uniform
Ornstein-Uhlenbeck meander.

- ``MeanWindField``: solves Laplace's equation once per obstacle layout on a finite-volume grid (scipy sparse direct
  solve instead of the spec's Jacobi/SOR: same field, solved exactly in milliseconds), for a unit inlet speed. The
  velocity lives on the faces of the cells (a staggered grid), so the wall-normal component is exactly zero on walls
  and obstacles; the field at any point is a bilinear interpolation of the face velocities. Potential flow is linear
  in the inlet speed, so one solve serves every wind speed (scale by ``U``).
- ``ou_transition``: the exact joint law of the OU state after ``h`` seconds and of its integral over those ``h``
  seconds, given the start; it lets a puff update cover a whole decision step without substeps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve

#: Axis-aligned boxes ``(x_min, x_max, y_min, y_max)``.
Box = tuple[float, float, float, float]


class MeanWindField:
    """
    Mean wind of a closed ventilated room ``[0, length] x [-half_width, half_width]`` with inlet at ``x = 0`` and
    outlet at ``x = length``, for a unit inlet speed: ``dphi/dn = 0`` on the side walls and obstacles,
    ``dphi/dx = 1`` at the inlet, ``phi = 0`` at the outlet, ``w = grad phi``.

    :param obstacles: boxes (on the grid: their edges are rounded to the nearest cell face)
    :param length: room length along the wind (m)
    :param half_width: half the room width (m)
    :param cell: grid spacing (m)
    """

    def __init__(self, obstacles: Sequence[Box] = (), length: float = 10.0, half_width: float = 3.0, cell: float = 0.1):
        self.length, self.half_width, self.cell = length, half_width, cell
        nx, ny = round(length / cell), round(2 * half_width / cell)
        self.nx, self.ny = nx, ny
        xc = (np.arange(nx) + 0.5) * cell
        yc = -half_width + (np.arange(ny) + 0.5) * cell
        solid = np.zeros((nx, ny), dtype=bool)
        for x0, x1, y0, y1 in obstacles:
            solid |= (xc[:, None] > x0) & (xc[:, None] < x1) & (yc[None, :] > y0) & (yc[None, :] < y1)
        self.solid = solid
        phi = self._solve(solid)
        # Face velocities: u on x-faces (nx + 1, ny), v on y-faces (nx, ny + 1); zero through walls and solids.
        u = np.zeros((nx + 1, ny))
        open_x = ~solid[:-1] & ~solid[1:]
        u[1:-1] = np.where(open_x, (phi[1:] - phi[:-1]) / cell, 0.0)
        u[0] = np.where(~solid[0], 1.0, 0.0)  # inlet flux
        u[-1] = np.where(~solid[-1], (0.0 - phi[-1]) / (cell / 2), 0.0)  # outlet, phi = 0 on the face
        v = np.zeros((nx, ny + 1))
        open_y = ~solid[:, :-1] & ~solid[:, 1:]
        v[:, 1:-1] = np.where(open_y, (phi[:, 1:] - phi[:, :-1]) / cell, 0.0)
        self.u, self.v = u, v
        self.uniform = not solid.any()

    def _solve(self, solid: np.ndarray) -> np.ndarray:
        """Finite-volume Laplace solve on the fluid cells; :return: ``phi`` per cell (0 in solids)"""
        nx, ny, h = self.nx, self.ny, self.cell
        index = -np.ones((nx, ny), dtype=np.int64)
        fluid = ~solid
        index[fluid] = np.arange(int(fluid.sum()))
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        diag = np.zeros(int(fluid.sum()))
        rhs = np.zeros(int(fluid.sum()))
        # Interior faces between two fluid cells: flux (phi_j - phi_i) / h, scaled by h (unit depth): coefficient 1.
        for a, b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                     ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):  # fmt: skip
            both = fluid[a] & fluid[b]
            i, j = index[a][both], index[b][both]
            rows += [i, j]
            cols += [j, i]
            vals += [np.ones(len(i)), np.ones(len(i))]
            np.subtract.at(diag, i, 1.0)
            np.subtract.at(diag, j, 1.0)
        inlet = index[0][fluid[0]]
        rhs[inlet] += 1.0 * h  # div(grad phi) = 0 with inflow flux U * h through each inlet face (U = 1)
        outlet = index[-1][fluid[-1]]
        np.subtract.at(diag, outlet, 2.0)  # (0 - phi) / (h / 2) * h
        n = len(diag)
        rows.append(np.arange(n))
        cols.append(np.arange(n))
        vals.append(diag)
        matrix = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
        solution = spsolve(matrix, rhs)
        phi = np.zeros((nx, ny))
        phi[fluid] = solution
        return phi

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """
        :param points: ``(..., 2)`` positions (clipped into the room)
        :return: ``(..., 2)`` mean wind for a unit inlet speed (bilinear in the face velocities)
        """
        if self.uniform:
            out = np.zeros(points.shape)
            out[..., 0] = 1.0
            return out
        h = self.cell
        x = np.clip(points[..., 0], 0.0, self.length) / h
        y = (np.clip(points[..., 1], -self.half_width, self.half_width) + self.half_width) / h
        # u nodes at (i, j + 0.5), v nodes at (i + 0.5, j) in cell units.
        u = _bilinear(self.u, x, y - 0.5)
        v = _bilinear(self.v, x - 0.5, y)
        return np.stack([u, v], axis=-1)

    def aligned_with(self, boxes: np.ndarray) -> bool:
        """:return: whether every edge of ``boxes`` lies on a cell face (then :meth:`in_solid` equals a box test)"""
        if len(boxes) == 0:
            return False
        edges = np.concatenate([boxes[:, :2].ravel(), boxes[:, 2:].ravel() + self.half_width]) / self.cell
        return bool(np.allclose(edges, np.round(edges), atol=1e-9))

    def in_solid(self, points: np.ndarray) -> np.ndarray:
        """
        :param points: ``(..., 2)`` positions
        :return: ``(...)`` whether each lies in a solid cell (outside the room counts as open)
        """
        i = np.floor(points[..., 0] / self.cell).astype(np.int64)
        j = np.floor((points[..., 1] + self.half_width) / self.cell).astype(np.int64)
        inside = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        flat = np.take(self.solid.ravel(), np.clip(i, 0, self.nx - 1) * self.ny + np.clip(j, 0, self.ny - 1))
        return flat & inside


def _bilinear(grid: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of ``grid[i, j]`` at fractional indices (clamped to the grid)."""
    nx, ny = grid.shape
    gx = np.clip(gx, 0.0, nx - 1.000001)
    gy = np.clip(gy, 0.0, ny - 1.000001)
    i, j = gx.astype(np.int64), gy.astype(np.int64)
    fx, fy = gx - i, gy - j
    # One flat index and np.take: about 3x faster than four 2-D fancy-index gathers on the env's small arrays.
    flat = grid.ravel()
    k = i * ny + j
    low = np.take(flat, k) * (1 - fx) + np.take(flat, k + ny) * fx
    high = np.take(flat, k + 1) * (1 - fx) + np.take(flat, k + ny + 1) * fx
    return low * (1 - fy) + high * fy


def ou_transition(
    w0: np.ndarray, h: np.ndarray, tau: float, sigma: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """
    Exact step of ``dw = -w / tau dt + sigma sqrt(2 / tau) dW`` (stationary std ``sigma``) over ``h`` seconds,
    jointly with ``I = int_0^h w dt``; both are Gaussian given ``w0``:
    ``E[w_h] = a w0``, ``Var = sigma^2 (1 - a^2)``; ``E[I] = tau (1 - a) w0``,
    ``Var = sigma^2 tau^2 (2 h / tau - 3 + 4 a - a^2)``; ``Cov = sigma^2 tau (1 - a)^2``, with ``a = exp(-h / tau)``.

    :param w0: ``(B, 2)`` start states
    :param h: ``(B,)`` durations (0 allowed: nothing changes)
    :param tau: correlation time (s)
    :param sigma: ``(B,)`` stationary standard deviations
    :param noise: ``(B, 2, 2)`` standard normals: ``[..., 0, :]`` for the state, ``[..., 1, :]`` for the integral
    :return: ``w_h`` and ``I``, both ``(B, 2)``
    """
    a = np.exp(-h / tau)
    var_w = sigma**2 * (1 - a * a)
    var_i = sigma**2 * tau**2 * np.maximum(2 * h / tau - 3 + 4 * a - a * a, 0.0)
    cov = sigma**2 * tau * (1 - a) ** 2
    # Cholesky of [[var_w, cov], [cov, var_i]] per row.
    l11 = np.sqrt(var_w)
    l21 = np.divide(cov, l11, out=np.zeros_like(cov), where=l11 > 0)
    l22 = np.sqrt(np.maximum(var_i - l21 * l21, 0.0))
    w_h = a[:, None] * w0 + l11[:, None] * noise[:, 0]
    integral = (tau * (1 - a))[:, None] * w0 + l21[:, None] * noise[:, 0] + l22[:, None] * noise[:, 1]
    return w_h, integral


def ou_path(
    w0: np.ndarray, lengths: np.ndarray, tau: float, sigma: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """
    :func:`ou_transition` chained over consecutive segments, without a Python loop: the states solve the linear
    recurrence ``w_{s+1} = a_s w_s + e_s``, i.e. ``w_s = exp(-t_s / tau) (w_0 + sum_{j<s} e_j exp(t_{j+1} / tau))``
    with ``t_s`` the start time of segment ``s``.

    :param w0: ``(B, 2)`` start states
    :param lengths: ``(B, S)`` segment durations (zeros allowed)
    :param tau: correlation time (s)
    :param sigma: ``(B,)`` stationary standard deviations
    :param noise: ``(B, S, 2, 2)`` standard normals (state, integral) per segment
    :return: the final states ``(B, 2)`` and the integral over each segment ``(B, S, 2)``
    """
    a = np.exp(-lengths / tau)
    s2 = (sigma**2)[:, None]
    var_w = s2 * (1 - a * a)
    var_i = s2 * tau**2 * np.maximum(2 * lengths / tau - 3 + 4 * a - a * a, 0.0)
    cov = s2 * tau * (1 - a) ** 2
    l11 = np.sqrt(var_w)
    l21 = np.divide(cov, l11, out=np.zeros_like(cov), where=l11 > 0)
    l22 = np.sqrt(np.maximum(var_i - l21 * l21, 0.0))
    kick = l11[..., None] * noise[:, :, 0]  # e_s
    starts = np.cumsum(lengths, axis=1) - lengths  # t_s
    ends = starts + lengths  # t_{s+1}
    shift = ends[:, -1:]  # measure times from the end: exponents stay <= 0 except in the sum, bounded by e^(T/tau)
    weighted = np.cumsum(kick * np.exp((ends - shift) / tau)[..., None], axis=1)
    prior = np.concatenate([np.zeros_like(weighted[:, :1]), weighted[:, :-1]], axis=1)
    w_start = np.exp(-starts / tau)[..., None] * w0[:, None, :] + np.exp((shift - starts) / tau)[..., None] * prior
    integrals = (tau * (1 - a))[..., None] * w_start + l21[..., None] * noise[:, :, 0] + l22[..., None] * noise[:, :, 1]
    w_end = a[:, -1, None] * w_start[:, -1] + kick[:, -1]
    return w_end, integrals
