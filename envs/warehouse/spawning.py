"""Where the AGVs and their targets start: rejection sampling over the free floor (SPEC 1.3)."""

from __future__ import annotations

import math

import numpy as np

from envs.warehouse.config import WarehouseConfig, free_of_shelves

#: Spawn rejection sampling: candidates per draw, and draws before everything is sampled again (SPEC 1.3).
_BLOCK = 16
_MAX_TRIES = 1000


def _draw(rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return rng.uniform(low, high, size=(_BLOCK, 2))


def spawn(rng: np.random.Generator, config: WarehouseConfig) -> tuple[np.ndarray, np.ndarray]:
    """
    Starts and targets of one copy by rejection sampling (SPEC 1.3): AGVs clear of shelves and walls and
    ``2 r_a + 0.02`` apart, targets clear of shelves and walls and ``r_a + r_g + 0.1`` from their AGV. After
    ``1000`` rejected candidates everything is sampled again.

    :param rng: the copy's generator
    :param config: the task
    :return: AGV positions ``(N, 2)`` and target positions ``(N, 2)``
    """
    c = config
    r_a, r_g, w = c.agent_radius, c.target_radius, c.world_half
    low, high = np.full(2, -w + r_a), np.full(2, w - r_a)
    if c.agent_spawn_region is not None:
        region = np.asarray(c.agent_spawn_region, dtype=np.float64)
        low, high = np.maximum(low, region[:, 0]), np.minimum(high, region[:, 1])
        if (low >= high).any():
            raise ValueError(f"agent_spawn_region {c.agent_spawn_region} leaves no floor inside the walls")
    t_low, t_high = np.full(2, -w + r_g), np.full(2, w - r_g)
    min_pair, min_goal = 2 * r_a + 0.02, c.arrival_distance + 0.1
    for _ in range(100):
        agents: list[np.ndarray] = []
        tries = 0
        while len(agents) < c.n_agents and tries < _MAX_TRIES:
            block = _draw(rng, low, high)
            ok = free_of_shelves(block, c, r_a)
            for p, free in zip(block, ok, strict=True):
                tries += 1
                if free and all(math.dist(p, q) >= min_pair for q in agents):
                    agents.append(p)
                    if len(agents) == c.n_agents:
                        break
        if len(agents) < c.n_agents:
            continue
        targets: list[np.ndarray] = []
        while len(targets) < c.n_agents and tries < 2 * _MAX_TRIES:
            block = _draw(rng, t_low, t_high)
            ok = free_of_shelves(block, c, r_g)
            for g, free in zip(block, ok, strict=True):
                tries += 1
                if free and math.dist(g, agents[len(targets)]) >= min_goal:
                    targets.append(g)
                    if len(targets) == c.n_agents:
                        break
        if len(targets) == c.n_agents:
            return np.array(agents), np.array(targets)
    raise RuntimeError(
        f"could not place {c.n_agents} AGVs and targets in layout {c.layout!r} (world_half={w}, radius {r_a}): "
        "use fewer AGVs, a smaller agent_size or a larger agent_spawn_region"
    )
