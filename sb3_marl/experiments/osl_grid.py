"""
The odor-source-localization grid (seed 001): the ablation PPO / PPO+AV / PPO+W / AVW-PPO, DQN, and the heuristic
baselines, in the six conditions of SPEC 2.5.

The four PPO variants are one class, ``--algo avwppo`` (:class:`sb3_marl.AVWPPO`), with its switches set per row
over ``zoo_configs/avwppo.yml`` (SPEC 2.4's hyperparameters): ``aux_value`` (auxiliary value head) and ``w_wind``
(wind-guided reward), plus the env's ``wind_obs`` (the wind blocks of the observation, SPEC 2.3). "PPO" and "PPO+AV"
see no wind at all; "PPO+W" gets wind in the state and the reward (SPEC 2.4). With ``aux_value="none", w_wind=0``
AVWPPO is SB3's PPO bit for bit (``tests/test_avwppo.py``).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sb3_marl.experiments.grid import GridRow, RunSpec

#: Condition name -> env id: three turbulence levels without obstacles at 0.5 m/s, then the obstacle room at medium
#: turbulence and three wind speeds (the paper's Tab. 4).
OSL_CONDITIONS: dict[str, str] = {
    "low": "OdorSource-Low-v0",
    "medium": "OdorSource-Medium-v0",
    "high": "OdorSource-High-v0",
    "obstacles_u0.25": "OdorSource-Obstacles-Wind0.25-v0",
    "obstacles_u0.5": "OdorSource-Obstacles-Wind0.5-v0",
    "obstacles_u1.0": "OdorSource-Obstacles-Wind1.0-v0",
}
TURBULENCE_CONDITIONS: tuple[str, ...] = ("low", "medium", "high")
OBSTACLE_CONDITIONS: tuple[str, ...] = ("obstacles_u0.25", "obstacles_u0.5", "obstacles_u1.0")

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


@dataclass(frozen=True)
class OslRunSpec(RunSpec):
    """A training run of the odor grid: a :class:`RunSpec` on the condition's env id logging :data:`OSL_METRICS`."""

    @property
    def env_id(self) -> str:
        """The env id of the condition."""
        return OSL_CONDITIONS[self.scenario]

    def argv(self, out: Path) -> list[str]:
        """
        :param out: the run folder
        :return: arguments of ``python -m sb3_marl.experiments.run_one``
        """
        return [*super().argv(out), "--metrics", *OSL_METRICS]


def build_osl_grid(
    names: Sequence[str],
    conditions: Sequence[str],
    seeds: Iterable[int],
    registered: Collection[str],
    timesteps: int | None = None,
    eval_episodes: int = 1000,
) -> tuple[list[OslRunSpec], list[str]]:
    """
    Every (learned method, condition, seed), seed-major; heuristic names are skipped (they are evaluated, not run).

    :param names: method names (keys of :data:`OSL_GRID` or :data:`HEURISTICS`)
    :param conditions: keys of :data:`OSL_CONDITIONS`
    :param seeds: training seeds
    :param registered: the ``--algo`` names that exist (``sb3_marl.registry.ALGOS``)
    :param timesteps: agent-steps per run (``None``: the zoo config's ``n_timesteps``)
    :param eval_episodes: episodes of the deterministic evaluation
    :return: the runs and the learned names left out because their ``--algo`` is not registered
    :raises KeyError: on an unknown method or condition
    """
    unknown = [name for name in names if name not in OSL_GRID and name not in HEURISTICS]
    if unknown:
        raise KeyError(f"unknown method(s) {unknown}; known: {', '.join([*OSL_GRID, *HEURISTICS])}")
    bad = [c for c in conditions if c not in OSL_CONDITIONS]
    if bad:
        raise KeyError(f"unknown condition(s) {bad}; known: {', '.join(OSL_CONDITIONS)}")
    rows = [OSL_GRID[name] for name in OSL_GRID if name in names]
    missing = [row.name for row in rows if row.algo not in registered]
    runs = [
        OslRunSpec(row, condition, seed, timesteps, eval_episodes, CURVE_WINDOW)
        for seed in seeds
        for condition in conditions
        for row in rows
        if row.algo in registered
    ]
    return runs, missing
