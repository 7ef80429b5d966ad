"""
The experiment grid: which ``--algo`` run stands for which of the paper's methods, with which settings.

One row per paper name (:data:`GRID`). ``config`` says whose configuration it is: ``"paper"`` = the paper's values
(MADDPG/DDPG, Table 1) or the SPEC's stated choice for a baseline the paper leaves unspecified (SPEC 3.4: IQL, VDN,
AC); ``"tuned"`` = a configuration of ours that the paper does not have (IPPO, MAPPO). The hyperparameters of a row
are *overrides* of the algorithm's zoo config block (``zoo_configs/<algo>.yml``); its env kwargs are merged over the
block's ``env_kwargs``.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Table 2's scenarios, ``<attackers>v<defenders>``.
SCENARIOS: tuple[str, ...] = ("2v2", "3v2", "5v3", "6v4")

#: Episodes of the paper's training-time evaluation (mean of the last 1000 training episodes).
TRAINING_WINDOW = 1000

#: Base seed of the separate deterministic evaluation: env copy ``k`` is seeded ``EVAL_SEED + k``, for every run.
EVAL_SEED = 10_000


@dataclass(frozen=True)
class GridRow:
    """
    :param name: paper name as typed on the command line and used in run folder names (``maddpg``, ``iql``, ...)
    :param label: paper name as printed in the tables (``MADDPG``, ``IQL``, ...)
    :param algo: ``--algo`` name of the run (a key of ``sb3_marl.registry.ALGOS``)
    :param config: ``"paper"`` or ``"tuned"`` (see the module docstring)
    :param hyperparams: overrides of the zoo config block (``-params``)
    :param env_kwargs: env kwargs merged over the block's ``env_kwargs``
    :param note: where the configuration comes from
    """

    name: str
    label: str
    algo: str
    config: str
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    note: str = ""


#: Table 1 of the paper for MADDPG / DDPG (zoo_configs/maddpg.yml's `default` block), passed explicitly because the
#: DefenseAttack entries of that file hold the tuned configuration.
PAPER_MADDPG = {"n_envs": 8, "learning_rate": 0.01, "train_freq": 100, "learning_starts": 40960}
#: The paper's game: no shaping bonus, Appendix A observation.
PAPER_GAME = {"event_bonus": 0.0, "time_in_obs": False, "attacker_order": "index", "status_in_obs": False}
#: The game options of the tuned MADDPG (zoo_configs/maddpg.yml), for the tuned baselines.
TUNED_GAME = {"event_bonus": 2.0, "time_in_obs": True, "attacker_order": "threat", "status_in_obs": True}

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
    GridRow(
        "maddpg_tuned",
        "MADDPG",
        "maddpg",
        "tuned",
        note=(
            "zoo_configs/maddpg.yml: an update every env step at lr 1e-3; +2 per capture / -2 per hit, t/T, attackers"
            " by threat with active flags in the observation; deterministic actions: argmax (one-hot of the largest logit)"
        ),
    ),
    # The baselines with MADDPG's tuned game options (so that the ordering compares methods, not observations).
    GridRow("iql_tuned", "IQL", "dqn", "tuned", env_kwargs={**TUNED_GAME, "action_type": "discrete"}, note="DQN, tuned game"),
    GridRow("vdn_tuned", "VDN", "vdn", "tuned", env_kwargs={**TUNED_GAME, "action_type": "discrete"}, note="VDN, tuned game"),
    GridRow(
        "ddpg_tuned",
        "DDPG",
        "maddpg",
        "tuned",
        hyperparams={"local_critic": True},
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


def _kv(values: Mapping[str, Any]) -> list[str]:
    """:return: ``key:value`` items for a ``StoreDict`` flag; JSON values are YAML, which the flag parses"""
    return [f"{key}:{json.dumps(value)}" for key, value in values.items()]


@dataclass(frozen=True)
class RunSpec:
    """
    One training run of the grid.

    :param row: the paper method
    :param scenario: the scenario (``2v2`` ...)
    :param seed: the training seed
    :param timesteps: agent-steps to train (``None``: the zoo config's ``n_timesteps``)
    :param eval_episodes: episodes of the deterministic evaluation of the final model
    :param window: training episodes of the paper's evaluation
    """

    row: GridRow
    scenario: str
    seed: int
    timesteps: int | None = None
    eval_episodes: int = 1000
    window: int = TRAINING_WINDOW

    @property
    def name(self) -> str:
        """Run folder name: ``<paper-name>_<scenario>_s<seed>``."""
        return f"{self.row.name}_{self.scenario}_s{self.seed}"

    @property
    def env_id(self) -> str:
        """The env id of the scenario."""
        return env_id(self.scenario)

    def argv(self, out: Path) -> list[str]:
        """
        :param out: the run folder
        :return: arguments of ``python -m sb3_marl.experiments.run_one``
        """
        argv = [
            "--out",
            str(out),
            "--paper-name",
            self.row.name,
            "--config-label",
            self.row.config,
            "--scenario",
            self.scenario,
            "--eval-episodes",
            str(self.eval_episodes),
            "--window",
            str(self.window),
            "--algo",
            self.row.algo,
            "--env",
            self.env_id,
            "--seed",
            str(self.seed),
            "--eval-freq",
            "-1",
        ]
        if self.timesteps is not None:
            argv += ["-n", str(self.timesteps)]
        if self.row.hyperparams:
            argv += ["-params", *_kv(self.row.hyperparams)]
        if self.row.env_kwargs:
            argv += ["--env-kwargs", *_kv(self.row.env_kwargs)]
        return argv


def build_grid(
    names: Sequence[str],
    scenarios: Sequence[str],
    seeds: Iterable[int],
    registered: Collection[str],
    timesteps: int | None = None,
    eval_episodes: int = 1000,
    window: int = TRAINING_WINDOW,
) -> tuple[list[RunSpec], list[str]]:
    """
    Every (method, scenario, seed), seed-major so that an interrupted grid has whole seeds done.

    :param names: paper names (keys of :data:`GRID`)
    :param scenarios: scenarios
    :param seeds: training seeds
    :param registered: the ``--algo`` names that exist (``sb3_marl.registry.ALGOS``)
    :param timesteps: agent-steps per run (``None``: the zoo config's)
    :param eval_episodes: episodes of the deterministic evaluation
    :param window: training episodes of the paper's evaluation
    :return: the runs and the paper names left out because their ``--algo`` is not registered
    :raises KeyError: on an unknown paper name or scenario
    """
    unknown = [name for name in names if name not in GRID]
    if unknown:
        raise KeyError(f"unknown method(s) {unknown}; known: {', '.join(GRID)}")
    bad = [scenario for scenario in scenarios if scenario not in SCENARIOS]
    if bad:
        raise KeyError(f"unknown scenario(s) {bad}; known: {', '.join(SCENARIOS)}")
    rows = [GRID[name] for name in GRID if name in names]
    missing = [row.name for row in rows if row.algo not in registered]
    runs = [
        RunSpec(row, scenario, seed, timesteps, eval_episodes, window)
        for seed in seeds
        for scenario in scenarios
        for row in rows
        if row.algo in registered
    ]
    return runs, missing
