"""
# Smart-warehouse AGV navigation

| Import | `from envs import warehouse_v0` or `pettingzoo.make("parallel", "Warehouse-Small-5-v0")` |
|---|---|
| Agents | `agv_0..N-1` (N = 5 or 10); AGV i drives to target i |
| Action space | `Box(0, 1, (5,))` read as a probability vector `[left, right, up, down, stop]`, or `Discrete(5)` |
| Observation space | `Box(-inf, inf, (2N + 4,))` (14 / 24), plus `obs_rays` range readings, plus 3 with `geodesic_obs` |
| Parallel API | yes |

Seed 000 (AGV path planning in a smart warehouse): N AGVs (discs of radius 0.075) and N targets (radius 0.04) on
the floor `[-1, 1]^2` with hard walls, among square shelves: `none`, `small` (2x2 shelves of side 0.40) or `large`
(5x5 shelves of side 0.16), both covering 16 % of the floor (SPEC 1.2 A8). AGVs are MPE particles (SPEC 0.2): force
`((right - left), (up - down)) * 5`, damping 0.25, dt 0.1, soft contact with each other and with the shelves
(centre-to-box distance), no speed cap. AGVs and targets start uniform over free floor.

**Observation** (SPEC 1.3): own velocity, own position, own target offset `g_i - p_i`, the other AGVs' offsets
`p_j - p_i` in index order; with `obs_rays=8` eight range readings (wall, shelf or AGV within 0.5, in [0, 1]);
with `geodesic_obs=True` (off by default) the route round the shelves (`envs/warehouse/geodesic.py`, the planner's
free-floor distance field `Grid.field_to`, cached per target cell): the unit direction a shortest path leaves the AGV
in and the geodesic distance to the target / `2 world_half` (+3 dims, last).

**Reward** (eq. 1): `r_i = -|p_i - g_i| + 2 * 1[|p_i - g_i| <= r_a + r_g]` (`arrival_bonus="once"`: the +2 only on the
first contact), minus `collision_penalty` per AGV or shelf touched (default 0); `reward_sharing="team"` gives every
AGV `R = sum_i r_i` (eq. 2). `geodesic_shaping=True` (off by default) adds potential-based shaping
`shaping_gamma * Phi(s') - Phi(s)`, `Phi = -geodesic distance / shaping_scale` (Ng, Harada & Russell 1999), to each
AGV's eq. (1) reward before sharing; `shaping_gamma` must be the learner's `gamma` (the env cannot see it, so the
config passes it, e.g. `--env-kwargs geodesic_shaping:true shaping_gamma:0.95` with the zoo's `gamma: 0.95`).
`distance_to="parking_point"` (off by default) measures eq. (1)'s distance term from the target's parking point (where
the AGV touches it with its body clear of the shelves) instead of its centre; the bonus and `D_ep` still use the centre.
`arrival_speed=v` (off by default) pays the +2 only while the AGV touches its target at speed `v` or less.

**Termination vs truncation**: never terminated; truncated at `max_cycles` (25). AGVs keep moving after arriving.

**Infos**: `collisions_agv`, `collisions_shelf` (episode so far) and `arrived` (AGVs touching their target now); at
the end of an episode `metrics`: `reward_per_agent`, `reward_team`, `D_ep` (sum over steps of the mean distance to
targets), `final_distance`, `arrival_rate`, `arrived_ever_rate`, `first_arrival_step`, `collisions_agv`,
`collisions_shelf`, `path_length`, `lower_bound_steps` (SPEC 1.6).

**State**: not provided. **Versions**: v0, the paper's task with SPEC 1.2's choices.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from envs.core.batched_env import BatchedParallelEnv
from envs.warehouse.config import WarehouseConfig
from envs.warehouse.policies import REFERENCE_POLICIES
from envs.warehouse.scenario import WarehouseCore


class WarehouseEnv(BatchedParallelEnv):
    """
    PettingZoo ParallelEnv of one warehouse; every keyword is a ``WarehouseConfig`` field.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``WarehouseConfig`` fields (n_agents, layout, max_cycles, obs_rays, ...)
    """

    metadata = {
        "name": "warehouse_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    config_class = WarehouseConfig
    core_class = WarehouseCore

    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy straight_line``), see ``policies.py``.
    reference_policies = REFERENCE_POLICIES

    @staticmethod
    def make_renderer(config: WarehouseConfig, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (pygame, imported here)"""
        from envs.warehouse.rendering import WarehouseRenderer

        return WarehouseRenderer(config, render_mode)


def parallel_env(**kwargs: Any) -> WarehouseEnv:
    """:return: the ParallelEnv"""
    return WarehouseEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """:return: the AEC version"""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """:return: the AEC version with PettingZoo's order enforcing"""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
