"""
The Table 2 grid: which ``--algo`` run stands for which of the paper's methods, with which settings.

One row per paper name (:data:`GRID`). ``config`` says whose configuration it is: ``"paper"`` = the paper's values
(MADDPG/DDPG, Table 1) or the SPEC's stated choice for a baseline the paper leaves unspecified (SPEC 3.4: IQL, VDN,
AC); ``"tuned"`` = a configuration of ours that the paper does not have (IPPO, MAPPO). The hyperparameters of a row
are *overrides* of the algorithm's zoo config block (``zoo_configs/<algo>.yml``); its env kwargs are merged over the
block's ``env_kwargs``.
"""

from __future__ import annotations

from dataclasses import dataclass

from sb3_marl.experiments.core.flags import GridFlags
from sb3_marl.experiments.core.grid import Grid, GridRow, RunSpec

#: Table 2's scenarios, ``<attackers>v<defenders>``.
SCENARIOS: tuple[str, ...] = ("2v2", "3v2", "5v3", "6v4")

#: Table 1 of the paper for MADDPG / DDPG (zoo_configs/maddpg.yml's `default` block), passed explicitly because the
#: DefenseAttack entries of that file hold the tuned configuration.
PAPER_MADDPG = {"n_envs": 8, "learning_rate": 0.01, "train_freq": 100, "learning_starts": 40960}
#: The paper's game: no shaping bonus, Appendix A observation.
PAPER_GAME = {"event_bonus": 0.0, "time_in_obs": False, "attacker_order": "index", "status_in_obs": False}
#: The game options of the tuned MADDPG (zoo_configs/maddpg.yml), for the tuned baselines.
TUNED_GAME = {"event_bonus": 2.0, "time_in_obs": True, "attacker_order": "threat", "status_in_obs": True}

#: The updates of the tuned MADDPG rows: zoo_configs/maddpg.yml's DefenseAttack blocks (one gradient step of 1024 per
#: env step) and its 5v3 block (two of 512: twice the updates per sample; results/table2_5v3_diagnosis.md).
ONE_UPDATE = {"batch_size": 1024, "gradient_steps": 1}
TWO_UPDATES = {"batch_size": 512, "gradient_steps": 2}
_TUNED_NOTE = (
    "zoo_configs/maddpg.yml: an update every env step at lr 1e-3; +2 per capture / -2 per hit, t/T, attackers"
    " by threat with active flags in the observation; deterministic actions: argmax (one-hot of the largest logit)"
)
_ROWS = (
    GridRow("ac", "AC", "a2c", "paper", note="SPEC 3.4: independent A2C, parameter sharing, lr 7e-4, n_steps 40"),
    GridRow(
        "iql", "IQL", "dqn", "paper", env_kwargs={"action_type": "discrete"}, note="SPEC 3.4: independent DQN on Discrete(5)"
    ),
    GridRow("vdn", "VDN", "vdn", "paper", env_kwargs={"action_type": "discrete"}, note="SPEC 3.4: IQL's values, Q_tot sum"),
    GridRow(
        "ddpg",
        "DDPG",
        "maddpg",
        "paper",
        hyperparams={**PAPER_MADDPG, "local_critic": True},
        env_kwargs=PAPER_GAME,
        note="Table 1; MADDPG with local critics",
    ),
    GridRow("maddpg", "MADDPG", "maddpg", "paper", hyperparams=PAPER_MADDPG, env_kwargs=PAPER_GAME, note="Table 1"),
    GridRow("maddpg_tuned", "MADDPG", "maddpg", "tuned", hyperparams=ONE_UPDATE, note=_TUNED_NOTE),
    GridRow(
        "maddpg_2updates",
        "MADDPG",
        "maddpg",
        "tuned, 2 updates",
        hyperparams=TWO_UPDATES,
        note="the tuned row with two gradient steps of 512 per env step (twice the updates per sample; "
        "zoo_configs/maddpg.yml's 5v3 block; results/table2_5v3_diagnosis.md)",
    ),
    # The baselines with MADDPG's tuned game options (so that the ordering compares methods, not observations).
    GridRow("iql_tuned", "IQL", "dqn", "tuned", env_kwargs={**TUNED_GAME, "action_type": "discrete"}, note="DQN, tuned game"),
    GridRow("vdn_tuned", "VDN", "vdn", "tuned", env_kwargs={**TUNED_GAME, "action_type": "discrete"}, note="VDN, tuned game"),
    GridRow(
        "ddpg_tuned",
        "DDPG",
        "maddpg",
        "tuned",
        hyperparams={**ONE_UPDATE, "local_critic": True},
        note="zoo_configs/maddpg.yml (as MADDPG tuned) with local critics",
    ),
    GridRow("ippo", "IPPO", "ppo", "tuned", note="not in the paper: parameter-shared PPO (zoo_configs/ppo.yml)"),
    GridRow("mappo", "MAPPO", "mappo", "tuned", note="not in the paper: centralized-critic PPO"),
)

#: Paper name -> row, in the order of the paper's Table 2 (baselines first, MADDPG last), then the extras.
GRID: dict[str, GridRow] = {row.name: row for row in _ROWS}

#: The methods of the paper's Table 2.
TABLE2_ALGOS: tuple[str, ...] = ("maddpg", "ddpg", "vdn", "iql", "ac")

#: The paper name whose rows are tested against the best baseline.
REFERENCE = "maddpg"
#: Per configuration, the MADDPG row tested against that configuration's best baseline.
REFERENCES = {"paper": "maddpg", "tuned": "maddpg_tuned"}


def env_id(scenario: str) -> str:
    """
    :param scenario: ``2v2``, ``3v2``, ``5v3`` or ``6v4``
    :return: the env id, ``DefenseAttack-<scenario>-v0``
    """
    return f"DefenseAttack-{scenario}-v0"


@dataclass(frozen=True)
class DefenseRunSpec(RunSpec):
    """A run of the Table 2 grid: a :class:`~sb3_marl.experiments.core.grid.RunSpec` on ``DefenseAttack-<scenario>-v0``."""

    env_id_of = staticmethod(env_id)


#: Table 2's grid.
TABLE2 = Grid(GRID, SCENARIOS, DefenseRunSpec)
#: Every (method, scenario, seed) of Table 2, seed-major (:meth:`~sb3_marl.experiments.core.grid.Grid.build`).
build_table2_grid = TABLE2.build


#: The flags that choose the runs of the grid.
FLAGS = GridFlags(
    TABLE2,
    (6, "seeds 0..K-1 (the paper has 6)"),
    ("--algos", TABLE2_ALGOS, "the paper's method names"),
    window=True,
    aggregate="table2.md and the plots",
)
