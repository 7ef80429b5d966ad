"""
Geodesic (free-floor) distance to a target, for the warehouse's ``geodesic_obs`` and ``geodesic_shaping`` options.

The distance field of a target is the planner's (``Grid.field_to``: 8-connected Dijkstra over the free cells of the
occupancy grid, no corner cutting past shelves), computed once per target cell and cached by the grid. An AGV at
``p`` reads it through the ``WINDOW`` x ``WINDOW`` cells around its own cell: its geodesic distance is
``min_c field[c] + |p - c|`` (the field lifted to continuous positions, also where ``p`` itself is too close to a
shelf to be a free cell), and its direction is the unit vector towards the minimizing cell among those at least
``LOOKAHEAD_CELLS`` cells away that ``p`` sees past the shelves grown by the AGV radius (the first in sight of the
``CANDIDATES`` best; the best if it sees none), i.e. the way a shortest path leaves ``p`` without cutting a corner.
Near the target (within ``LOOKAHEAD_CELLS`` cells of geodesic distance), or where no free cell is in the window, the
direction is straight at the target.
"""

from __future__ import annotations

import numpy as np

from envs.warehouse.config import WarehouseConfig
from envs.warehouse.planning import CELL, Grid, grid_of

#: Side of the window of cells an AGV reads the field in (odd); it reaches past the band of non-free cells that
#: surrounds every shelf and wall (``r_a + 0.02``, about 2.4 cells).
WINDOW = 7
#: Minimum distance, in cells, of the cell the direction points to (the step a shortest path takes from ``p``).
LOOKAHEAD_CELLS = 2.0
#: How many of the best cells are checked for a line of sight (the direction's cell is the first one in sight).
CANDIDATES = 6
#: Shelves checked for the line of sight: the nearest ones (4 surround any aisle crossing of the grid layouts).
NEAR_SHELVES = 4


class GeodesicField:
    """
    Geodesic distance and direction to each AGV's target, vectorized over copies and AGVs.

    :param config: the task (its layout and AGV radius define the grid)
    """

    def __init__(self, config: WarehouseConfig) -> None:
        self.grid: Grid = grid_of(config)
        self.world_half = config.world_half
        self.shelves = config.shelf_centres
        self.grown = config.shelf_half + config.agent_radius
        half = WINDOW // 2
        dy, dx = np.mgrid[-half : half + 1, -half : half + 1]
        self._offsets = np.stack([dy.ravel(), dx.ravel()], axis=-1)  # (W*W, 2) as (row, col)
        self._centres = self.grid.centres.reshape(-1, 2)

    def fields(self, targets: np.ndarray) -> np.ndarray:
        """
        :param targets: ``(..., 2)`` target positions
        :return: ``(..., size * size)`` their distance fields (metres, ``inf`` off the free floor)
        """
        flat = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        out = np.stack([self.grid.field_to(g).ravel() for g in flat]) if len(flat) else np.zeros((0, self.grid.size**2))
        return out.reshape(*np.shape(targets)[:-1], -1)

    def query(self, fields: np.ndarray, pos: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        :param fields: ``(..., size * size)`` distance fields (``fields(goal)``)
        :param pos: ``(..., 2)`` AGV positions
        :param goal: ``(..., 2)`` their targets
        :return: geodesic distances ``(...)`` and unit directions of descent ``(..., 2)``
        """
        n = self.grid.size
        cell = np.floor((pos + self.world_half) / CELL).astype(np.int64)  # (..., 2) as (col, row)
        rows = np.clip(cell[..., 1, None] + self._offsets[:, 0], 0, n - 1)
        cols = np.clip(cell[..., 0, None] + self._offsets[:, 1], 0, n - 1)
        index = rows * n + cols  # (..., W*W)
        values = np.take_along_axis(fields, index, axis=-1)
        gap = self._centres[index] - pos[..., None, :]  # (..., W*W, 2)
        length = np.sqrt(np.einsum("...i,...i->...", gap, gap))
        total = values + length
        straight = goal - pos
        euclid = np.sqrt(np.einsum("...i,...i->...", straight, straight))
        dist = total.min(axis=-1)
        lost = ~np.isfinite(dist)  # no free cell in the window, or the target is cut off
        dist = np.where(lost, euclid, dist)
        ahead = np.where(length >= LOOKAHEAD_CELLS * CELL, total, np.inf)
        # The CANDIDATES best cells, best first; the first one in sight past the grown shelves (else the best).
        order = np.argsort(ahead, axis=-1)[..., :CANDIDATES]
        steps = np.take_along_axis(gap, order[..., None], axis=-2)  # (..., K, 2)
        costs = np.take_along_axis(ahead, order, axis=-1)
        if len(self.shelves):
            # Only the NEAR_SHELVES shelves nearest to the AGV can be in the way of a step of at most WINDOW / 2 cells.
            gaps = self.shelves - pos[..., None, :]  # (..., S, 2)
            near = np.argsort(np.einsum("...i,...i->...", gaps, gaps), axis=-1)[..., :NEAR_SHELVES]
            centres = np.broadcast_to(self.shelves[near][..., None, :, :], (*steps.shape[:-1], near.shape[-1], 2))
            hidden = _hits(pos[..., None, :], steps, centres, self.grown)
            pick = np.where(hidden.all(axis=-1), 0, np.argmin(hidden | ~np.isfinite(costs), axis=-1))
        else:
            pick = np.zeros(costs.shape[:-1], dtype=np.int64)
        step = np.take_along_axis(steps, pick[..., None, None], axis=-2)[..., 0, :]
        best_cost = np.take_along_axis(costs, pick[..., None], axis=-1)[..., 0]
        step_len = np.sqrt(np.einsum("...i,...i->...", step, step))[..., None]
        direct = lost | (dist <= LOOKAHEAD_CELLS * CELL) | ~np.isfinite(best_cost)
        straight_dir = straight / np.maximum(euclid, 1e-12)[..., None]
        direction = np.where(direct[..., None], straight_dir, step / np.maximum(step_len, 1e-12))
        return dist, direction


def _hits(start: np.ndarray, step: np.ndarray, centres: np.ndarray, half: float) -> np.ndarray:
    """
    Slab test of segments against open boxes, each segment against its own boxes.

    :param start: ``(..., 1, 2)`` or ``(..., K, 2)`` segment starts
    :param step: ``(..., K, 2)`` segment vectors
    :param centres: ``(..., K, S, 2)`` box centres per segment
    :param half: half the box side
    :return: ``(..., K)``: the segment passes through one of its boxes
    """
    d = step[..., None, :]
    lo = centres - half - start[..., None, :]
    hi = centres + half - start[..., None, :]
    flat = np.abs(d) < 1e-12
    safe = np.where(flat, 1.0, d)
    a, b = lo / safe, hi / safe
    inside_slab = (lo < 0) & (hi > 0)
    a = np.where(flat, np.where(inside_slab, -np.inf, np.inf), a)
    b = np.where(flat, np.where(inside_slab, np.inf, -np.inf), b)
    t0 = np.maximum(np.minimum(a, b).max(axis=-1), 0.0)
    t1 = np.minimum(np.maximum(a, b).min(axis=-1), 1.0)
    return np.asarray((t1 - t0 > 1e-9).any(axis=-1))
