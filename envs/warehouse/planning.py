"""
Prioritized space-time A* for the warehouse AGVs (a planning reference, SPEC 1.4).

The floor is an occupancy grid of ``CELL`` = 0.04 cells (its centres fall on the aisle centres of both shelf
layouts); a cell is free when its centre is at least ``r_a + 0.02`` from every shelf and wall. An AGV moves one cell
(4-connected) or waits per substep, ``SUBSTEPS`` = 3 substeps per env step: 0.12 per step, which the dead-beat
controller can follow (full thrust gives 0.2 per step along an axis, less diagonally). AGVs are planned one after
the other, the longest first; each avoids the cells within ``2 r_a + 0.04`` of the AGVs planned before it, over a
window of one env step either side of every substep, and parks on a free cell within ``r_a + r_g - 0.03`` of its
target that nobody needs later. The heuristic is the exact single-agent grid distance (a breadth-first search from the
goal cells), so the sum of those distances is a lower bound on the sum of costs of any plan on this grid.
"""

from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from envs.warehouse.config import WarehouseConfig, free_of_shelves

CELL = 0.04
SUBSTEPS = 3
_MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


@dataclass
class GridPlan:
    """
    :param paths: ``(N, H + 1, 2)`` planned positions per substep (the last one held afterwards)
    :param arrival: ``(N,)`` substep at which each AGV reaches the cell it parks on (``H`` if it never does)
    :param lower_bound: sum over AGVs of their single-agent grid distance, in env steps
    :param failures: AGVs whose search found no parking cell within the horizon (they stop where they got closest)
    """

    paths: np.ndarray
    arrival: np.ndarray
    lower_bound: float
    failures: int

    @property
    def sum_of_costs(self) -> float:
        """Sum over AGVs of the env steps until they reach their parking cell."""
        return float(np.ceil(self.arrival / SUBSTEPS).sum())

    def waypoints(self, step: int) -> np.ndarray:
        """:return: ``(N, 2)`` the planned positions after env step ``step``"""
        k = min(step * SUBSTEPS, self.paths.shape[1] - 1)
        return np.asarray(self.paths[:, k])


class Grid:
    """
    The occupancy grid of a layout.

    :param config: the task
    """

    def __init__(self, config: WarehouseConfig) -> None:
        self.config = config
        self.size = round(2 * config.world_half / CELL)
        axis = -config.world_half + CELL / 2 + CELL * np.arange(self.size)
        self.axis = axis
        xs, ys = np.meshgrid(axis, axis, indexing="xy")  # [row = y, col = x]
        self.centres = np.stack([xs, ys], axis=-1)
        self.free = free_of_shelves(self.centres, config, config.agent_radius + 0.02)
        radius = (2 * config.agent_radius + 0.04) / CELL
        span = int(np.ceil(radius))
        dy, dx = np.mgrid[-span : span + 1, -span : span + 1]
        keep = dx * dx + dy * dy <= radius * radius
        self.disc = np.stack([dy[keep], dx[keep]], axis=1)  # cell offsets another AGV must keep clear of
        self._graph = self._floor_graph()
        self._fields: dict[tuple[int, int], np.ndarray] = {}

    def _floor_graph(self) -> csr_matrix:
        """The free cells as an 8-connected graph with edge lengths in metres (no corner cutting past shelves)."""
        n = self.size
        index = np.arange(n * n).reshape(n, n)
        rows, cols, weights = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = self.free[max(0, -dr) : n - max(0, dr), max(0, -dc) : n - max(0, dc)]
            src = index[max(0, -dr) : n - max(0, dr), max(0, -dc) : n - max(0, dc)]
            dst = src + dr * n + dc
            ok = a & self.free.ravel()[dst]
            if dr and dc:  # diagonal: both side cells free
                ok &= self.free.ravel()[src + dr * n] & self.free.ravel()[src + dc]
            rows.append(src[ok])
            cols.append(dst[ok])
            weights.append(np.full(int(ok.sum()), CELL * float(np.hypot(dr, dc))))
        return csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n, n * n))

    def cell_of(self, point: np.ndarray) -> tuple[int, int]:
        """:return: the free cell ``(row, col)`` nearest to ``point``"""
        d = np.linalg.norm(self.centres - point, axis=-1)
        d[~self.free] = np.inf
        row, col = np.unravel_index(int(np.argmin(d)), d.shape)
        return int(row), int(col)

    def goal_cells(self, target: np.ndarray) -> np.ndarray:
        """:return: mask of the free cells from which an AGV touches ``target`` with a margin (the nearest one if none)"""
        reach = self.config.arrival_distance - 0.03
        mask = self.free & (np.linalg.norm(self.centres - target, axis=-1) <= reach)
        if not mask.any():
            mask = np.zeros_like(self.free)
            mask[self.cell_of(target)] = True
        return mask

    def distances(self, goals: np.ndarray) -> np.ndarray:
        """:return: 4-connected grid distance of every cell to the goal mask (breadth first; ``inf`` if cut off)"""
        dist = np.full(self.free.shape, np.inf)
        queue: deque[tuple[int, int]] = deque()
        for row, col in zip(*np.nonzero(goals), strict=True):
            dist[row, col] = 0.0
            queue.append((int(row), int(col)))
        n = self.size
        while queue:
            row, col = queue.popleft()
            nd = dist[row, col] + 1.0
            for dr, dc in _MOVES[1:]:
                r, c = row + dr, col + dc
                if 0 <= r < n and 0 <= c < n and self.free[r, c] and dist[r, c] > nd:
                    dist[r, c] = nd
                    queue.append((r, c))
        return dist

    def field_to(self, target: np.ndarray) -> np.ndarray:
        """
        8-connected floor distance (Dijkstra, scipy) of every cell to the goal cells of a target, cached per goal cell.

        :param target: ``(2,)``
        :return: ``(size, size)`` distances (``inf`` where cut off)
        """
        key = self.cell_of(target)
        if key not in self._fields:
            if len(self._fields) > 4096:
                self._fields.clear()
            goals = np.flatnonzero(self.goal_cells(target).ravel())
            dist = dijkstra(self._graph, directed=False, indices=goals, min_only=True)
            self._fields[key] = np.asarray(dist).reshape(self.free.shape)
        return self._fields[key]

    def reserve(self, reserved: np.ndarray, path: list[tuple[int, int]], window: int) -> None:
        """Mark the discs around a path's cells, ``window`` substeps either side, and around its end afterwards."""
        horizon = reserved.shape[0]
        n = self.size
        for t in range(horizon):
            row, col = path[min(t, len(path) - 1)]
            rows, cols = self.disc[:, 0] + row, self.disc[:, 1] + col
            ok = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
            lo, hi = max(0, t - window), min(horizon, t + window + 1)
            reserved[lo:hi, rows[ok], cols[ok]] = True


def _search(
    grid: Grid, start: tuple[int, int], goals: np.ndarray, h: np.ndarray, reserved: np.ndarray
) -> tuple[list[tuple[int, int]], bool]:
    """
    Space-time A* from ``start`` at substep 0 to a goal cell that stays unreserved until the horizon.

    :return: the cells per substep up to the arrival, and whether a goal was reached (else: the path to the cell
        closest to the goal that was reached)
    """
    horizon = reserved.shape[0] - 1
    n = grid.size
    # reserved_later[t, r, c]: someone needs the cell at substep t or later (no place to park from t on).
    reserved_later = np.flip(np.logical_or.accumulate(np.flip(reserved, axis=0), axis=0), axis=0)
    seen = np.zeros(reserved.shape, dtype=bool)
    parent: dict[tuple[int, int, int], tuple[int, int, int]] = {}
    start_state = (0, *start)
    heap: list[tuple[float, int, int, int]] = [(float(h[start]), 0, start[0], start[1])]
    seen[start_state] = True
    best, best_h = start_state, float(h[start])
    while heap:
        _, negt, row, col = heapq.heappop(heap)
        t = -negt
        if goals[row, col] and not reserved_later[t, row, col]:
            return _unwind(parent, (t, row, col)), True
        if h[row, col] < best_h or (h[row, col] == best_h and t < best[0]):
            best, best_h = (t, row, col), float(h[row, col])
        if t >= horizon:
            continue
        for dr, dc in _MOVES:
            r, c = row + dr, col + dc
            if not (0 <= r < n and 0 <= c < n) or not grid.free[r, c] or seen[t + 1, r, c] or reserved[t + 1, r, c]:
                continue
            seen[t + 1, r, c] = True
            parent[(t + 1, r, c)] = (t, row, col)
            heapq.heappush(heap, (t + 1 + float(h[r, c]), -(t + 1), r, c))
    return _unwind(parent, best), False


def _unwind(parent: dict[tuple[int, int, int], tuple[int, int, int]], state: tuple[int, int, int]) -> list[tuple[int, int]]:
    cells = [(state[1], state[2])]
    while state in parent:
        state = parent[state]
        cells.append((state[1], state[2]))
    return cells[::-1]


_GRIDS: dict[WarehouseConfig, Grid] = {}


def grid_of(config: WarehouseConfig) -> Grid:
    """:return: the (cached) occupancy grid of a layout"""
    if config not in _GRIDS:
        _GRIDS[config] = Grid(config)
    return _GRIDS[config]


def plan_copy(starts: np.ndarray, targets: np.ndarray, config: WarehouseConfig, restarts: int = 3) -> GridPlan:
    """
    Prioritized planning for the AGVs of one copy, longest single-agent distance first; while some AGV finds no
    plan, plan again with the failed AGVs first (at most ``restarts`` more times) and keep the plan with the fewest
    failures, then the lowest sum of costs.

    :param starts: ``(N, 2)`` AGV positions
    :param targets: ``(N, 2)`` their targets
    :param config: the task
    :param restarts: extra priority orders to try
    :return: the plan
    """
    grid = grid_of(config)
    start_cells = [grid.cell_of(p) for p in starts]
    goal_masks = [grid.goal_cells(g) for g in targets]
    heuristics = [grid.distances(mask) for mask in goal_masks]
    single = np.array([h[cell] for h, cell in zip(heuristics, start_cells, strict=True)])
    finite = single[np.isfinite(single)]
    lower_bound = float(np.ceil(finite / SUBSTEPS).sum())
    order = np.argsort(-np.where(np.isfinite(single), single, -1.0), kind="stable").tolist()
    best: GridPlan | None = None
    for _ in range(restarts + 1):
        plan, failed = _plan_in_order(grid, order, start_cells, goal_masks, heuristics, config)
        plan.lower_bound = lower_bound
        if best is None or (plan.failures, plan.sum_of_costs) < (best.failures, best.sum_of_costs):
            best = plan
        if not failed:
            break
        order = failed + [i for i in order if i not in failed]
    assert best is not None
    return best


def _plan_in_order(
    grid: Grid,
    order: list[int],
    start_cells: list[tuple[int, int]],
    goal_masks: list[np.ndarray],
    heuristics: list[np.ndarray],
    config: WarehouseConfig,
) -> tuple[GridPlan, list[int]]:
    """:return: the plan for one priority order and the AGVs that found no parking cell"""
    n = len(start_cells)
    horizon = config.max_cycles * SUBSTEPS
    reserved = np.zeros((horizon + 1, grid.size, grid.size), dtype=bool)
    paths = np.zeros((n, horizon + 1, 2))
    arrival = np.full(n, horizon, dtype=np.int64)
    failed: list[int] = []
    planned: set[int] = set()
    for i in order:
        blocked = reserved.copy()
        for j in range(n):  # the AGVs not planned yet still stand at their starts during the first env step
            if j != i and j not in planned:
                grid.reserve(blocked[: SUBSTEPS + 1], [start_cells[j]], 0)
        cells, reached = _search(grid, start_cells[i], goal_masks[i], heuristics[i], blocked)
        if reached:
            arrival[i] = len(cells) - 1
        else:
            failed.append(i)
        grid.reserve(reserved, cells, SUBSTEPS)
        planned.add(i)
        index = np.array([cells[min(t, len(cells) - 1)] for t in range(horizon + 1)])
        paths[i] = grid.centres[index[:, 0], index[:, 1]]
    return GridPlan(paths=paths, arrival=arrival, lower_bound=0.0, failures=len(failed)), failed
