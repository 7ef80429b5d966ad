"""
The odor-source-localization grid (seed 001): the ablation PPO / PPO+AV / PPO+W / AVW-PPO, DQN, and the heuristic
baselines, in the six conditions of SPEC 2.5 and the same six in the large hall (``large_*``, issue 24).

The four PPO variants are one class, ``--algo avwppo`` (:class:`sb3_marl.AVWPPO`), with its switches set per row
over ``zoo_configs/avwppo.yml`` (SPEC 2.4's hyperparameters): ``aux_value`` (auxiliary value head) and ``w_wind``
(wind-guided reward), plus the env's ``wind_obs`` (the wind blocks of the observation, SPEC 2.3). "PPO" and "PPO+AV"
see no wind at all; "PPO+W" gets wind in the state and the reward (SPEC 2.4). With ``aux_value="none", w_wind=0``
AVWPPO is SB3's PPO bit for bit (``tests/test_avwppo.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

from sb3_marl.experiments.core.flags import GridFlags
from sb3_marl.experiments.core.grid import Grid, GridRow, RunSpec

#: Condition name -> env id: three turbulence levels without obstacles at 0.5 m/s, then the obstacle room at medium
#: turbulence and three wind speeds (the paper's Tab. 4).
OSL_CONDITIONS: dict[str, str] = {
    "low": "OdorSource-Low-v0",
    "medium": "OdorSource-Medium-v0",
    "high": "OdorSource-High-v0",
    "obstacles_u0.25": "OdorSource-Obstacles-Wind0.25-v0",
    "obstacles_u0.5": "OdorSource-Obstacles-Wind0.5-v0",
    "obstacles_u1.0": "OdorSource-Obstacles-Wind1.0-v0",
    "large_low": "OdorSource-Large-Low-v0",
    "large_medium": "OdorSource-Large-Medium-v0",
    "large_high": "OdorSource-Large-High-v0",
    "large_obstacles_u0.25": "OdorSource-Large-Obstacles-Wind0.25-v0",
    "large_obstacles_u0.5": "OdorSource-Large-Obstacles-Wind0.5-v0",
    "large_obstacles_u1.0": "OdorSource-Large-Obstacles-Wind1.0-v0",
}
TURBULENCE_CONDITIONS: tuple[str, ...] = ("low", "medium", "high")
OBSTACLE_CONDITIONS: tuple[str, ...] = ("obstacles_u0.25", "obstacles_u0.5", "obstacles_u1.0")
#: The six conditions of SPEC 2.5, run by default.
STANDARD_CONDITIONS: tuple[str, ...] = (*TURBULENCE_CONDITIONS, *OBSTACLE_CONDITIONS)
#: The same six in the large hall (issue 24), evaluated on fixed episodes (:mod:`sb3_marl.experiments.osl.fixed_episodes`).
LARGE_CONDITIONS: tuple[str, ...] = tuple(f"large_{c}" for c in STANDARD_CONDITIONS)

#: Metrics logged per training episode and kept from the final evaluation (the env's episode ``metrics``).
OSL_METRICS: tuple[str, ...] = ("success", "steps", "efficiency", "collisions", "LB")

#: Training episodes of a moving average in the curves.
CURVE_WINDOW = 200

_NO_WIND = {"wind_obs": False}

_ROWS: tuple[GridRow, ...] = (
    GridRow(
        "ppo",
        "PPO",
        "avwppo",
        "spec",
        hyperparams={"aux_value": "none", "w_wind": 0.0},
        env_kwargs=_NO_WIND,
        note="AVWPPO with both switches off = SB3's PPO; no wind in the observation",
    ),
    GridRow(
        "ppo_av",
        "PPO+AV",
        "avwppo",
        "spec",
        hyperparams={"aux_value": "mean", "w_wind": 0.0},
        env_kwargs=_NO_WIND,
        note="auxiliary value head (mean of the two heads); no wind",
    ),
    GridRow(
        "ppo_w",
        "PPO+W",
        "avwppo",
        "spec",
        hyperparams={"aux_value": "none", "w_wind": 0.2},
        env_kwargs={"wind_obs": True},
        note="wind in the observation and the wind-guided reward (w_wind 0.2); one value head",
    ),
    GridRow(
        "avwppo",
        "AVW-PPO",
        "avwppo",
        "spec",
        hyperparams={"aux_value": "mean", "w_wind": 0.2},
        env_kwargs={"wind_obs": True},
        note="both: auxiliary value head and wind (SPEC 2.4)",
    ),
    GridRow("dqn", "DQN", "dqn", "spec", note="SB3's DQN on the same observation (zoo_configs/dqn.yml)"),
)

#: Harder variants of the task: suffix -> (label, env options, what changes). Without the absolute position (a real
#: robot does not know where the source area is) and without the privileged distance reward.
_VARIANTS: dict[str, tuple[str, dict[str, Any], str]] = {
    "ego": ("egocentric", {"observation": "egocentric"}, "odometry from the start instead of the absolute position"),
    "odor": (
        "odor-only reward",
        {"reward_mode": "odor_only"},
        "reward without the distance shaping (odor increase, collisions, success)",
    ),
}


def _variant(row: GridRow, suffix: str) -> GridRow:
    """:return: ``row`` (PPO or AVW-PPO) on the harder variant ``suffix`` of the task"""
    label, env_kwargs, what = _VARIANTS[suffix]
    return replace(
        row,
        name=f"{row.name}_{suffix}",
        label=f"{row.label} ({label})",
        env_kwargs={**row.env_kwargs, **env_kwargs},
        note=f"{row.label} ({'with' if row.env_kwargs.get('wind_obs') else 'without'} wind); {what}",
    )


_ROWS = (*_ROWS, *(_variant(row, suffix) for suffix in _VARIANTS for row in _ROWS if row.name in ("ppo", "avwppo")))

#: Method name -> learned row, in table order.
OSL_GRID: dict[str, GridRow] = {row.name: row for row in _ROWS}

#: Heuristic baselines (the env's reference policies, SPEC 2.4) -> label; ``sweep`` never senses odor.
HEURISTICS: dict[str, str] = {
    "surge_cast": "surge-cast",
    "chemotaxis": "chemotaxis",
    "random": "random walk",
    "sweep": "sweep (no sensing)",
}

#: Methods run by default.
DEFAULT_OSL_ALGOS: tuple[str, ...] = ("ppo", "ppo_av", "ppo_w", "avwppo", "dqn", "surge_cast", "chemotaxis", "random")


def osl_env_id(scenario: str) -> str:
    """:return: the env id of a condition (:data:`OSL_CONDITIONS`)"""
    return OSL_CONDITIONS[scenario]


@dataclass(frozen=True)
class OslRunSpec(RunSpec):
    """
    A training run of the odor grid: a :class:`RunSpec` on the condition's env id logging :data:`OSL_METRICS`, run
    by :mod:`sb3_marl.experiments.osl.run_osl` (a large room's final evaluation is on the fixed episodes).
    """

    module: ClassVar[str] = "sb3_marl.experiments.osl.run_osl"
    metrics: ClassVar[tuple[str, ...]] = OSL_METRICS
    env_id_of = staticmethod(osl_env_id)


#: The odor grid (heuristics are known names, evaluated without training).
OSL = Grid(
    OSL_GRID, tuple(OSL_CONDITIONS), OslRunSpec, also_known=tuple(HEURISTICS), scenario_word="condition", window=CURVE_WINDOW
)
#: Every (learned method, condition, seed), seed-major (:meth:`~sb3_marl.experiments.core.grid.Grid.build`).
build_osl_grid = OSL.build


#: The flags that choose the runs of the grid.
FLAGS = GridFlags(
    OSL,
    (3, "training seeds 0..K-1 of the learned methods"),
    ("--algos", DEFAULT_OSL_ALGOS, "methods"),
    eval_episodes=(1000, "episodes of every deterministic evaluation"),
    save_freq=True,
    aggregate="the tables and plots",
)
