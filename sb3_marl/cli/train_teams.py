"""
``train.py --algo teams --env DefenseAttackTeams-5v3-v0``: two teams learning at once (seed 002, Table 3).

``teams`` is not an algorithm but a run of one model per team (:mod:`sb3_marl.teams`), so it is a value of
``--algo`` (the flag that picks what trains and which ``zoo_configs/<algo>.yml`` is read) handled here instead of by
rl-zoo3's ``ExperimentManager``, which builds exactly one model on one env. What is kept from rl-zoo3: the flags, the
log layout ``logs/teams/<env>_<run>/`` (zips, ``monitor.csv``, ``<env>/{config.yml, args.yml, command.txt}``) and
the run numbering (``rl_zoo3.utils.get_latest_run_id``). The run folder holds one zip per team,
``<env>_<team>.zip`` (``DefenseAttackTeams-5v3-v0_attacker.zip``, ``..._defender.zip``), each loadable alone with
``sb3_marl.load``. Not supported with ``--algo teams``: ``-i``, ``--resume``, ``--optimize``, ``--eval-freq``,
``--save-freq`` and ``--check-nan`` (they assume one model).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from huggingface_sb3 import EnvironmentName
from rl_zoo3.utils import get_latest_run_id
from stable_baselines3.common.callbacks import BaseCallback

from sb3_marl.cli.args import fail
from sb3_marl.config import ConfigError, TeamsConfig, load_team_hyperparams
from sb3_marl.registry import ALGOS
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.vec_env import EnvFactory, make_vec_env
from sb3_marl.vec_env.layout import team_of

#: The ``--algo`` value of team training.
TEAMS_ALGO = "teams"


def default_teams_config() -> Path:
    """:return: ``zoo_configs/teams.yml`` in the working directory if present, else in the repository root"""
    from sb3_marl.cli.experiment_manager import default_config_path

    return default_config_path(TEAMS_ALGO)


def env_teams(env_id: str, env_kwargs: Mapping[str, Any] | None) -> list[str]:
    """:return: the teams of an env's agents, in agent order (e.g. ``["attacker", "defender"]``)"""
    env = EnvFactory(env_id, dict(env_kwargs or {}))()
    try:
        return list(dict.fromkeys(team_of(agent) for agent in env.possible_agents))
    finally:
        env.close()


@dataclass
class TeamRun:
    """
    :param save_path: the run folder
    :param env_name: the env id as a file stem
    :param trainer: the trained models
    :param config: the run's configuration
    :param n_timesteps: agent-steps of the shared env asked for
    :param zips: team -> saved zip
    """

    save_path: Path
    env_name: str
    trainer: TeamTrainer
    config: TeamsConfig
    n_timesteps: int
    zips: dict[str, Path]


def read_teams_config(args: argparse.Namespace) -> TeamsConfig:
    """
    :param args: ``train.py`` arguments with ``--algo teams``
    :return: the block of ``--env`` from ``-conf`` (default ``zoo_configs/teams.yml``), with ``-params`` (``<team>.<key>``
        for one team) and ``--env-kwargs`` applied
    """
    path = Path(args.conf_file) if args.conf_file else default_teams_config()
    overrides: dict[str, Any] = dict(args.hyperparams or {})
    if args.env_kwargs:
        overrides["env_kwargs"] = dict(args.env_kwargs)
    block_kwargs = {**(overrides.get("env_kwargs") or {})}
    return load_team_hyperparams(path, args.env, ALGOS, team_names=env_teams(args.env, block_kwargs), overrides=overrides)


def run_teams(
    args: argparse.Namespace,
    callbacks: Mapping[str, BaseCallback | Sequence[BaseCallback] | None] | None = None,
    save_path: Path | None = None,
) -> TeamRun:
    """
    Train one model per team and save a zip per team.

    :param args: ``train.py`` arguments (``--algo teams``)
    :param callbacks: team -> callbacks of its model's ``learn``
    :param save_path: the run folder (default: rl-zoo3's ``<log folder>/teams/<env>_<run>``)
    :return: the run
    """
    config = read_teams_config(args)
    env_name = str(EnvironmentName(args.env))
    if save_path is None:
        log_path = f"{args.log_folder}/{TEAMS_ALGO}/"
        uuid_str = f"_{args.uuid_value}" if getattr(args, "uuid_value", "") else ""
        save_path = Path(log_path) / f"{env_name}_{get_latest_run_id(log_path, EnvironmentName(args.env)) + 1}{uuid_str}"
    params_path = save_path / env_name
    params_path.mkdir(parents=True, exist_ok=True)
    (params_path / "config.yml").write_text(yaml.safe_dump(config.saved, sort_keys=True))
    (params_path / "args.yml").write_text(yaml.safe_dump(dict(sorted(vars(args).items())), sort_keys=True))
    (params_path / "command.txt").write_text(" ".join(getattr(sys, "orig_argv", sys.argv)))
    print(f"Log path: {save_path}")
    n_timesteps = args.n_timesteps if args.n_timesteps > 0 else config.n_timesteps
    for team in config.algos:
        print(f"{team}: {config.algos[team]} {yaml.safe_dump(config.saved['teams'][team], default_flow_style=True).strip()}")
    env = make_vec_env(
        args.env, n_envs=config.n_envs, seed=args.seed, env_kwargs=config.env_kwargs, monitor_dir=str(save_path)
    )
    specs = {team: TeamModelSpec(ALGOS[algo], config.hyperparams[team], algo) for team, algo in config.algos.items()}
    trainer = TeamTrainer(
        env, specs, seed=args.seed, verbose=args.verbose, device=args.device, tensorboard_log=args.tensorboard_log or None
    )
    try:
        trainer.learn(n_timesteps, callbacks=callbacks, log_interval=args.log_interval if args.log_interval > 0 else 4)
    except KeyboardInterrupt:
        print("train.py: interrupted; saving the models as they are", file=sys.stderr)
    zips = trainer.save(save_path, env_name)
    for team, path in zips.items():
        print(f"Saved {team} model to {path}")
    trainer.close()
    return TeamRun(save_path, env_name, trainer, config, n_timesteps, zips)


#: ``train.py`` flags that team training does not take, with their "not given" value.
UNSUPPORTED_FLAGS = {
    "trained_agent": "",
    "resume": None,
    "optimize_hyperparameters": False,
    "save_freq": -1,
    "check_nan": False,
}


def train_teams(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """
    ``train.py --algo teams``: exit 2 on a flag team training does not take, 1 on a config error.

    :param parser: ``train.py``'s parser
    :param args: its arguments
    """
    for flag, unset in UNSUPPORTED_FLAGS.items():
        if getattr(args, flag, unset) not in (unset, None):
            fail(parser, f"--{flag.replace('_', '-')} is not supported with --algo teams (one model per team)")
    if args.eval_freq > 0 and "--eval-freq" in (getattr(sys, "argv", []) or []):
        print("train.py: --eval-freq is not used with --algo teams (evaluate the zips with python -m sb3_marl.evaluate)")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        run_teams(args)
    except ConfigError as err:
        print(f"train.py: config error: {err}", file=sys.stderr)
        sys.exit(1)
