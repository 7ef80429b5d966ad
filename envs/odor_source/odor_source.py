"""
# Odor source localization

| Import | `from envs import odor_source_v0` or `pettingzoo.make("parallel", "OdorSource-Medium-v0")` |
|---|---|
| Agents | `robot_0..n_robots-1` (default one robot) |
| Action space | `Discrete(8)`: move 0.25 m along heading k * 45 degrees, k = 0 is +x (downwind), counter-clockwise |
| Observation space | `Box(-2, 2, (27,))` |
| Parallel API | yes |

Seed 001 (AVW-PPO, Li et al. 2025) as SPEC 2.2-2.3 fills it in: a ventilated room x in [0, 10] m, y in [-3, 3] m, the
inlet at x = 0 blowing U (0.25, 0.5 or 1.0 m/s) along +x, around up to three box obstacles (potential flow), with an
Ornstein-Uhlenbeck meander; a CO source releases 10 puffs per second (Farrell's puff model) under one of three
turbulence levels. The source lies in x in [0.5, 2.5], the robots start in x in [6, 9.5] at least 4 m away; the
plume is warmed up 30 s before the first observation. Every decision is 0.5 s of plume time. A move that would
bring a robot (radius 0.15 m) into a wall or an obstacle is cancelled (a collision). Robots do not collide with
each other.

**Observation**: position `(x/5 - 1, y/3)` (with `observation="egocentric"`: displacement from the start,
`((x - x0)/5, (y - y0)/3)`), `c~ = clip(log10(1 + c)/3, 0, 1)` of the noisy concentration, detection `h = 1[c >= 1]`,
`dc~`, unit anemometer wind, its speed, steps since the last detection / 50 (1 before the first), the upwind
direction at the last detection, the range to walls and obstacles along the 8 headings / 2 m, the previous action
one-hot. `wind_obs=False` zeroes the wind entries 5-7 and 9-10.

**Reward**: `-0.05 + (d_prev - d) / 0.25 - 0.5 collision + 10 success`; with `reward_mode="odor_only"` the distance
term is `0.5 dc~`. The wind-guided term of AVW-PPO is not in the env: the algorithm adds it from the infos.

**Termination vs truncation**: termination when a robot is within 0.5 m of the source; truncation at 300 decisions.

**Infos** (per robot, every step): `wind` (anemometer reading, m/s), `detected`, `distance`, `LB`
(`ceil((d0 - 0.5)/0.25)`), `heading` (rad) and `action` of the last move, `collision`, `concentration`,
`condition`; at the end of an episode `metrics`: `success`, `steps`, `LB`, `efficiency` (`LB / steps`, successes),
`collisions`, `d0`, `search_time`, `condition`.

**State**: not provided. **Versions**: v0, SPEC 2's room.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from envs.core.batched_env import BatchedParallelEnv
from envs.odor_source.policies import REFERENCE_POLICIES
from envs.odor_source.scenario import OdorSourceConfig, OdorSourceCore, summarize


class OdorSourceEnv(BatchedParallelEnv):
    """
    PettingZoo ParallelEnv of one room; every keyword is an ``OdorSourceConfig`` field.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``OdorSourceConfig`` fields (n_robots, turbulence, wind_speed, obstacles, mixed, reward_mode, ...)
    """

    metadata = {
        "name": "odor_source_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    config_class = OdorSourceConfig
    core_class = OdorSourceCore

    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy surge_cast``), see ``policies.py``.
    reference_policies = REFERENCE_POLICIES

    @staticmethod
    def make_renderer(config: OdorSourceConfig, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (matplotlib, imported here)"""
        from envs.odor_source.rendering import OdorSourceRenderer

        return OdorSourceRenderer(config, render_mode)

    @staticmethod
    def summarize_metrics(metrics: list[dict[str, Any]]) -> dict[str, Any]:
        """:return: SR, ASS, ASS_all, efficiency, collisions, episodes over episode ``metrics`` (SPEC 2.6)"""
        return summarize(metrics)


def parallel_env(**kwargs: Any) -> OdorSourceEnv:
    """:return: the ParallelEnv"""
    return OdorSourceEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """:return: the AEC version"""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """:return: the AEC version with PettingZoo's order enforcing"""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
