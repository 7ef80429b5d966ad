"""The warehouse's geodesic options: the distance field, the route observation, potential-based shaping, defaults."""

from __future__ import annotations

import hashlib
import heapq
import math
from typing import Any, cast

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test

import envs  # noqa: F401  (registers the ids)
from envs.core.shelves import box_signed_distance
from envs.warehouse import WarehouseConfig, WarehouseCore, WarehouseEnv
from envs.warehouse.diagnostics import StepRecorder
from envs.warehouse.geodesic import GeodesicField
from envs.warehouse.planning import CELL, grid_of
from envs.warehouse.policies import straight_line_policy

STOP = np.array([0.0, 0.0, 0.0, 0.0, 1.0])


def core_of(n_copies: int = 1, **kwargs: Any) -> WarehouseCore:
    core = WarehouseCore(WarehouseConfig(**kwargs), n_copies)
    core.reset(np.arange(n_copies), [np.random.default_rng(k) for k in range(n_copies)])
    return core


def test_defaults_are_the_papers_task() -> None:
    """A fixed-seed rollout of Warehouse-Small-5-v0 gives the observations and rewards recorded before the options."""
    env = pettingzoo.make("parallel", "Warehouse-Small-5-v0")
    obs, _ = env.reset(seed=123)
    rng = np.random.default_rng(7)
    digest = hashlib.sha256()
    for agent in env.possible_agents:
        digest.update(obs[agent].tobytes())
    total = 0.0
    for _ in range(25):
        actions = {a: rng.dirichlet(np.ones(5)).astype(np.float32) for a in env.agents}
        obs, rewards, _, _, _ = env.step(actions)
        for agent in env.possible_agents:
            digest.update(obs[agent].tobytes())
            digest.update(np.float32(rewards[agent]).tobytes())
            total += float(rewards[agent])
    assert obs["agv_0"].shape == (14,)
    assert total == pytest.approx(-166.49767577648163, abs=1e-9)
    assert digest.hexdigest() == "00f21c9a5e461335673a80c6ceb1f4baf513db775397539dbdb1e42c62198045"


def _search(free: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Independent best-first search on the free cells: 8 moves of length CELL or CELL sqrt(2), no corner cutting."""
    n = free.shape[0]
    dist = np.full(free.shape, np.inf)
    heap: list[tuple[float, int, int]] = []
    for row, col in zip(*np.nonzero(goals), strict=True):
        dist[row, col] = 0.0
        heap.append((0.0, int(row), int(col)))
    heapq.heapify(heap)
    while heap:
        d, row, col = heapq.heappop(heap)
        if d > dist[row, col]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r, c = row + dr, col + dc
                if (dr, dc) == (0, 0) or not (0 <= r < n and 0 <= c < n) or not free[r, c]:
                    continue
                if dr and dc and not (free[row + dr, col] and free[row, col + dc]):
                    continue
                nd = d + CELL * math.hypot(dr, dc)
                if nd < dist[r, c] - 1e-12:
                    dist[r, c] = nd
                    heapq.heappush(heap, (nd, r, c))
    return dist


@pytest.mark.parametrize(("layout", "target"), [("small", (-0.45, -0.85)), ("large", (0.1, 0.55)), ("none", (0.3, 0.2))])
def test_field_is_the_shortest_free_floor_distance(layout: str, target: tuple[float, float]) -> None:
    grid = grid_of(WarehouseConfig(layout=layout))  # type: ignore[arg-type]
    goal = np.array(target)
    field = grid.field_to(goal)
    expected = _search(grid.free, grid.goal_cells(goal))
    np.testing.assert_allclose(field, expected, rtol=0, atol=1e-9)
    assert np.isfinite(field[grid.free]).all() and np.isinf(field[~grid.free]).all()


def test_direction_goes_round_a_shelf() -> None:
    """Behind the shelf at (-0.45, -0.45), the direction points to the nearer aisle, and following it reaches the
    target along a path about as long as the geodesic distance, clear of the shelves."""
    config = WarehouseConfig(layout="small")
    geo = GeodesicField(config)
    pos, goal = np.array([-0.35, -0.12]), np.array([-0.45, -0.85])
    fields = geo.fields(goal[None])
    dist, direction = geo.query(fields, pos[None], goal[None])
    assert direction[0, 0] > 0.9  # towards the aisle at x = 0, not into the shelf below
    assert np.linalg.norm(direction[0]) == pytest.approx(1.0)
    assert dist[0] > np.linalg.norm(goal - pos) + 0.3
    p, length = pos.copy(), 0.0
    for _ in range(500):
        _, u = geo.query(fields, p[None], goal[None])
        if np.linalg.norm(goal - p) <= config.arrival_distance:
            break
        p = p + 0.01 * u[0]
        length += 0.01
        signed, _ = box_signed_distance(p[None], config.shelf_centres, config.shelf_half)
        assert signed.min() >= config.agent_radius - 0.002  # no contact, up to the 0.01 steps of this walk
    assert np.linalg.norm(goal - p) <= config.arrival_distance
    assert length <= dist[0] + config.arrival_distance + 0.05


def test_observation_option() -> None:
    env = WarehouseEnv(geodesic_obs=True, obs_rays=8)
    obs, _ = env.reset(seed=3)
    assert all(o.shape == (14 + 8 + 3,) for o in obs.values())
    core = env.core
    plain = core_of(1)  # default task: the first 14 entries are the paper's observation
    assert plain.observations().shape[-1] == 14
    for agent, o in obs.items():
        assert np.linalg.norm(o[-3:-1]) == pytest.approx(1.0, abs=1e-5)
        i = env.possible_agents.index(agent)
        straight = np.linalg.norm(core.goal[0, i] - core.pos[0, i]) / 2
        assert o[-1] >= straight - 0.05  # geodesic distance / 2 is at least the straight one, up to the goal cells
    parallel_api_test(WarehouseEnv(geodesic_obs=True, geodesic_shaping=True, shaping_gamma=0.95), num_cycles=30)


def test_shaping_needs_the_learners_gamma() -> None:
    with pytest.raises(ValueError, match="shaping_gamma"):
        WarehouseConfig(geodesic_shaping=True)
    with pytest.raises(ValueError, match="shaping_gamma"):
        WarehouseConfig(geodesic_shaping=True, shaping_gamma=1.5)
    with pytest.raises(ValueError, match="shaping_gamma must be a number"):
        WarehouseConfig(geodesic_shaping=True, shaping_gamma="abc")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="geodesic_obs must be true or false"):
        WarehouseConfig(geodesic_obs="maybe")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shaping_scale"):
        WarehouseConfig(shaping_scale=0.0)


def test_shaping_of_a_closed_loop_sums_to_zero() -> None:
    """With gamma = 1 the shaping terms of a loop of states round a shelf, back to the start, sum to zero."""
    kwargs: dict[str, Any] = {"n_agents": 1, "layout": "small"}
    shaped, plain = core_of(1, geodesic_shaping=True, shaping_gamma=1.0, **kwargs), core_of(1, **kwargs)
    loop = [(0.0, 0.0), (0.0, -0.45), (0.0, -0.825), (-0.45, -0.825), (-0.825, -0.825), (-0.825, -0.45)]
    loop += [(-0.825, 0.0), (-0.45, 0.0), (0.0, 0.0)]
    for core in (shaped, plain):  # start at the loop's first state
        core.pos[0, 0], core.vel[:] = loop[0], 0.0
        core._geometry = None
        core.step(STOP[None, None])
    shaped.potential = shaped.potentials()
    terms = []
    for point in loop[1:]:
        rewards = []
        for core in (shaped, plain):
            core.pos[0, 0], core.vel[:] = point, 0.0  # put the AGV there at rest; "stop" keeps it there
            core._geometry = None
            rewards.append(float(core.step(STOP[None, None])[0][0, 0]))
            assert np.allclose(core.pos[0, 0], point)
        terms.append(rewards[0] - rewards[1])
    assert max(abs(t) for t in terms) > 1.0  # the potential does change along the loop
    assert sum(terms) == pytest.approx(0.0, abs=1e-4)


def test_shaped_return_differs_by_the_potentials() -> None:
    """On a recorded trajectory, sum_t gamma^t (r'_t - r_t) = gamma^T Phi(s_T) - Phi(s_0) for every AGV."""
    gamma, copies = 0.9, 3
    shaped = core_of(copies, geodesic_shaping=True, shaping_gamma=gamma)
    plain = core_of(copies)
    phi_0 = shaped.potentials()
    rng = np.random.default_rng(0)
    difference = np.zeros((copies, 5))
    for t in range(25):
        actions = rng.dirichlet(np.ones(5), size=(copies, 5))
        difference += gamma**t * (shaped.step(actions)[0].astype(np.float64) - plain.step(actions)[0])
    np.testing.assert_array_equal(shaped.pos, plain.pos)  # shaping does not change the dynamics
    np.testing.assert_allclose(difference, gamma**25 * shaped.potentials() - phi_0, atol=1e-4)


def test_step_recorder() -> None:
    """The diagnostics of the straight-line controller: shares in [0, 1], every shelf contact counted as blocked,
    the distance to go falling, most AGVs touching their target at the last step."""
    core = core_of(4)
    config = core.config
    recorder = StepRecorder(config)
    for _ in range(config.max_cycles):
        recorder.record(core)
        obs = core.observations().reshape(-1, config.obs_dim)
        core.step(straight_line_policy(config, obs, ["agv"] * len(obs)).reshape(4, config.n_agents, 5))
    out = recorder.summary()
    assert out["agent_steps"] == 4 * 5 * 25
    shares = [v for k, v in out.items() if "share" in k and isinstance(v, float) and np.isfinite(v)]
    assert shares and all(0.0 <= v <= 1.0 for v in shares)
    assert out["shelf_contact_given_clear"] == 0.0  # in contact the AGV is inside its grown shelf: always "blocked"
    assert out["distance_to_go"][24] < 0.5 * out["distance_to_go"][0]
    assert out["start_blocked_share"] > 0 and out["start_blocked_touching_at_last_step"] >= 0.8


def test_distance_to_the_parking_point() -> None:
    """``distance_to: parking_point`` swaps eq. (1)'s distance term only: the same dynamics and metrics, rewards that
    differ by ``|p - g| - |p - park|``, and a parking point that differs from the target near shelves only."""
    copies = 16
    parked = core_of(copies, layout="large", distance_to="parking_point")
    plain = core_of(copies, layout="large")
    np.testing.assert_array_equal(parked.goal, plain.goal)
    moved = np.linalg.norm(parked.park - parked.goal, axis=-1)
    assert (moved > 0).any() and (moved == 0).any()  # some targets are too close to a shelf for the body
    assert (moved <= parked.config.arrival_distance).all()  # the parked AGV still touches its target
    rng = np.random.default_rng(1)
    for _ in range(25):
        actions = rng.dirichlet(np.ones(5), size=(copies, 5))
        r_parked, r_plain = parked.step(actions)[0], plain.step(actions)[0]
        gap = np.linalg.norm(plain.pos - plain.goal, axis=-1) - np.linalg.norm(parked.pos - parked.park, axis=-1)
        np.testing.assert_allclose(r_parked - r_plain, gap, atol=1e-5)
    np.testing.assert_array_equal(parked.pos, plain.pos)
    np.testing.assert_array_equal(parked.distance_sum, plain.distance_sum)  # D_ep still measures to the target
    with pytest.raises(ValueError, match="distance_to must be one of"):
        WarehouseConfig(distance_to=cast(Any, "shelf"))  # a value the type does not allow, as a config file may give


def test_arrival_speed_pays_the_bonus_at_rest_only() -> None:
    """``arrival_speed``: the +2 of eq. (1) only while touching at that speed or less; the dynamics are the same."""
    slow = core_of(1, layout="none", n_agents=1, arrival_speed=0.5)
    plain = core_of(1, layout="none", n_agents=1)
    for core in (slow, plain):
        core.pos[:] = core.goal - np.array([0.1, 0.0])  # touching (r_a + r_g = 0.115), at rest
        core.vel[:] = 0.0
    right = np.array([[[0.0, 1.0, 0.0, 0.0, 0.0]]])
    r_slow, r_plain = slow.step(STOP[None, None])[0], plain.step(STOP[None, None])[0]
    assert r_slow == pytest.approx(r_plain) and r_plain[0, 0] > 1.5  # at rest on the target: the bonus
    for _ in range(2):  # full thrust across the target: faster than 0.5
        r_slow, r_plain = slow.step(right)[0], plain.step(right)[0]
    assert np.linalg.norm(slow.vel) > 0.5 and np.linalg.norm(slow.pos - slow.goal) <= slow.config.arrival_distance
    assert r_plain[0, 0] - r_slow[0, 0] == pytest.approx(slow.config.arrival_reward)
    np.testing.assert_array_equal(slow.pos, plain.pos)
    with pytest.raises(ValueError, match="arrival_speed must be a speed > 0"):
        WarehouseConfig(arrival_speed=0)
