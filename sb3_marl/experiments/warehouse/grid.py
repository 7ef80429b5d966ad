"""
The warehouse grid (seed 000): which ``--algo`` run stands for which method, on which scenario, with which settings.

Rows are :class:`~sb3_marl.experiments.core.grid.GridRow` s, like Table 2's: ``config="paper"`` is SPEC 1.4's decoding of
the paper (5000 episodes of 25 steps, batch 64, lr 1e-2, gamma 0.95, one update per env step, one env copy), passed
explicitly; ``config="tuned"`` is the zoo config block (``zoo_configs/<algo>.yml``), ours. A run's budget is counted
in episodes (``--episodes``): ``episodes x 25 x N`` agent-steps, one copy episode per ``25 x N`` agent-steps.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from typing import ClassVar

from sb3_marl.experiments.core.flags import GridFlags
from sb3_marl.experiments.core.grid import Grid, GridRow, RunSpec, build_grid

#: The paper's four scenarios (Figs. 7-14), ``<Layout>-<AGVs>``; env id ``Warehouse-<scenario>-v0``.
WAREHOUSE_SCENARIOS: tuple[str, ...] = ("Small-5", "Small-10", "Large-5", "Large-10")

#: Steps per episode (SPEC 1.2 A5).
EPISODE_STEPS = 25

#: Episodes per run in the paper (SPEC 1.1).
PAPER_EPISODES = 5000

#: The episode by which the paper's curves have converged (the quality bar is measured there).
BAR_EPISODE = 3000

#: The quality bars (issue 19), relative to the references evaluated on the same episodes. The best learned method:
#: D_ep below the straight-line controller's and the planner's, arrival at T at least this, and contact steps at most
#: the straight-line controller's.
BEST_ARRIVAL = 0.95
#: The paper's algorithm (MADDPG): arrival at T at least this, D_ep at most the straight-line controller's, and
#: converged by :data:`BAR_EPISODE`: its mean D_ep there within :data:`CONVERGED_TOLERANCE` of the one at
#: :data:`PAPER_EPISODES` (both over :data:`CURVE_WINDOW` training episodes).
PAPER_ARRIVAL = 0.9
CONVERGED_TOLERANCE = 0.05

#: Training episodes of a moving average (SPEC 0.3: 50 for seed 000).
CURVE_WINDOW = 50

#: The metrics logged per training episode and kept from the final evaluation (SPEC 1.6).
WAREHOUSE_METRICS: tuple[str, ...] = (
    "D_ep",
    "final_distance",
    "arrival_rate",
    "arrived_ever_rate",
    "first_arrival_step",
    "collisions_agv",
    "collisions_shelf",
    "path_length",
    "lower_bound_steps",
    "reward_per_agent",
    "reward_team",
)

#: SPEC 1.4, the paper's MADDPG set-up (the rest, 2 x 64 ReLU and tau 0.01, is the same in every block).
PAPER_WAREHOUSE_MADDPG = {
    "n_envs": 1,
    "learning_rate": 0.01,
    "batch_size": 64,
    "gamma": 0.95,
    "train_freq": 1,
    "gradient_steps": 1,
}
#: The paper's task: eq. (1) with its +2 on every step in contact, each AGV its own reward.
PAPER_WAREHOUSE_ENV = {"arrival_bonus": "per_step", "reward_sharing": "individual", "collision_penalty": 0.0}

#: The env options of the ``maddpg_tuned`` rows, before the zoo blocks took the geodesic ones.
TUNED_WAREHOUSE_ENV = {"obs_rays": 8, "geodesic_obs": False, "geodesic_shaping": False, "collision_penalty": 0.25}
_TUNED_NOTE = "the zoo block's learner (8 copies, batch 512, lr 3e-3), 8 range readings, -0.25 per contact step"
_GEODESIC_NOTE = (
    "zoo_configs/%s.yml (Warehouse-* blocks): the geodesic route to the target's parking point observed and as "
    "potential-based shaping (`geodesic_obs`, `geodesic_shaping`), -1 per contact step, 1.5M agent-steps"
)
_ROWS = (
    GridRow(
        "maddpg",
        "MADDPG",
        "maddpg",
        "paper",
        hyperparams=PAPER_WAREHOUSE_MADDPG,
        env_kwargs=PAPER_WAREHOUSE_ENV,
        note="SPEC 1.4: one copy, batch 64, lr 1e-2, gamma 0.95, one gradient step per env step",
    ),
    GridRow(
        "maddpg_4copies",
        "MADDPG",
        "maddpg",
        "tuned",
        hyperparams={**PAPER_WAREHOUSE_MADDPG, "n_envs": 4, "learning_rate": 3e-3, "batch_size": 256},
        env_kwargs={**PAPER_WAREHOUSE_ENV, "collision_penalty": 0.25, "obs_rays": 0},
        note="a first tuning: 4 copies, batch 256, lr 3e-3, -0.25 per contact step, the paper's observation",
    ),
    GridRow("maddpg_tuned", "MADDPG", "maddpg", "tuned", env_kwargs=TUNED_WAREHOUSE_ENV, note=_TUNED_NOTE),
    GridRow(
        "maddpg_penalty1",
        "MADDPG",
        "maddpg",
        "tuned",
        env_kwargs={**TUNED_WAREHOUSE_ENV, "collision_penalty": 1.0},
        note="as `maddpg_tuned` with -1 (not -0.25) per contact step",
    ),
    GridRow(
        "maddpg_geodesic",
        "MADDPG",
        "maddpg",
        "tuned",
        note="zoo_configs/maddpg.yml (Warehouse-* blocks): the `maddpg_tuned` learner with "
        + _GEODESIC_NOTE.split(": ", 1)[1].replace("1.5M agent-steps", "5000 copy-episodes"),
    ),
    GridRow("ippo", "IPPO", "ppo", "tuned", note="not in the paper: parameter-shared PPO, " + _GEODESIC_NOTE % "ppo"),
    GridRow("mappo", "MAPPO", "mappo", "tuned", note="not in the paper: centralized-critic PPO, " + _GEODESIC_NOTE % "mappo"),
)

#: Method name -> row.
WAREHOUSE_GRID: dict[str, GridRow] = {row.name: row for row in _ROWS}

#: The methods run by default.
DEFAULT_ALGOS: tuple[str, ...] = ("maddpg", "maddpg_geodesic", "ippo", "mappo")


def warehouse_env_id(scenario: str) -> str:
    """
    :param scenario: ``Small-5``, ``Small-10``, ``Large-5`` or ``Large-10``
    :return: the env id, ``Warehouse-<scenario>-v0``
    """
    return f"Warehouse-{scenario}-v0"


def n_agents_of(scenario: str) -> int:
    """:return: the AGV count of a scenario (``Small-10`` -> 10)"""
    return int(scenario.rsplit("-", 1)[-1])


def episodes_to_timesteps(episodes: int, scenario: str) -> int:
    """:return: agent-steps of ``episodes`` copy episodes of the scenario"""
    return int(episodes) * EPISODE_STEPS * n_agents_of(scenario)


@dataclass(frozen=True)
class WarehouseRunSpec(RunSpec):
    """A run of the warehouse grid: a :class:`RunSpec` on ``Warehouse-<scenario>-v0`` logging SPEC 1.6's metrics."""

    metrics: ClassVar[tuple[str, ...]] = WAREHOUSE_METRICS
    env_id_of = staticmethod(warehouse_env_id)


#: The warehouse grid.
WAREHOUSE = Grid(WAREHOUSE_GRID, WAREHOUSE_SCENARIOS, WarehouseRunSpec, window=CURVE_WINDOW)


def build_warehouse_grid(
    names: Sequence[str],
    scenarios: Sequence[str],
    seeds: Iterable[int],
    registered: Collection[str],
    episodes: int | None = None,
    eval_episodes: int = 200,
) -> tuple[list[WarehouseRunSpec], list[str]]:
    """
    Every (method, scenario, seed), seed-major (one seed of every scenario before the second seed of any).

    :param episodes: training episodes per run, turned into agent-steps per scenario (``None``: the zoo config's)
    :return: :func:`~sb3_marl.experiments.core.grid.build_grid`'s runs and missing methods
    """

    def make(row: GridRow, scenario: str, seed: int) -> WarehouseRunSpec:
        steps = None if episodes is None else episodes_to_timesteps(episodes, scenario)
        return WarehouseRunSpec(row, scenario, seed, steps, eval_episodes, WAREHOUSE.window)

    return build_grid(WAREHOUSE, names, scenarios, seeds, make, registered)


#: The flags that choose the runs of the grid.
FLAGS = GridFlags(
    WAREHOUSE,
    (3, "seeds 0..K-1 (3 per scenario, SPEC 1.5)"),
    ("--algos", DEFAULT_ALGOS, "methods"),
    ("--episodes", "training episodes per run (default: the zoo config's)"),
    eval_episodes=(200, "episodes of the deterministic evaluations"),
    save_freq=True,
    aggregate="warehouse.md and the plots",
)
