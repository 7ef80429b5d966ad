"""
``train.py --algo teams --env DefenseAttackTeams-5v3-v0``: two teams learning at once (seed 002, Table 3).

``teams`` is not an algorithm but a run of one model per team (:mod:`sb3_marl.teams`), so it is a value of
``--algo`` (the flag that picks what trains and which ``zoo_configs/<algo>.yml`` is read) handled here instead of by
rl-zoo3's ``ExperimentManager``, which builds exactly one model on one env. What is kept from rl-zoo3: the flags, the
log layout ``logs/teams/<env>_<run>/`` (zips, ``monitor.csv``, ``<env>/{config.yml, args.yml, command.txt}``) and
the run numbering (``rl_zoo3.utils.get_latest_run_id``). The run folder holds one zip per team,
``<env>_<team>.zip`` (``DefenseAttackTeams-5v3-v0_attacker.zip``, ``..._defender.zip``), each loadable alone with
``sb3_marl.load``. ``--save-freq N`` writes team checkpoints (both teams' models, replay buffers and one manifest,
at one env step, every ``N`` agent-steps of the shared env: :mod:`sb3_marl.teams.team_checkpoints`) and ``--resume
RUN_DIR`` continues a run in its folder from its latest valid one, to the original ``-n`` (the run's flags are reused;
flags that define the run must not change). Not supported with ``--algo teams``: ``-i``, ``--optimize``,
``--eval-freq`` and ``--check-nan`` (they assume one model).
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
from sb3_marl.common.shaping_discount import with_placeholder_discounts
from sb3_marl.config import ConfigError, check_overrides
from sb3_marl.registry import ALGOS, TEAMS_ALGO
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.learner_options import LEARNER_KEYS
from sb3_marl.teams.schema import TEAM_KEYS, TEAMS_TOP_KEYS, TeamSpec, TeamsRun, load_team_hyperparams
from sb3_marl.teams.team_checkpoints import TeamCheckpointer, resume_teams
from sb3_marl.vec_env import EnvFactory, make_vec_env
from sb3_marl.vec_env.layout import team_of


def default_teams_config() -> Path:
    """:return: ``zoo_configs/teams.yml`` in the working directory if present, else the installed one (package data)"""
    from sb3_marl.zoo_configs import default_config_path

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
    :param resumed_from: agent-steps of the checkpoint the run resumed from (0: a new run)
    """

    save_path: Path
    env_name: str
    trainer: TeamTrainer
    config: TeamsRun
    n_timesteps: int
    zips: dict[str, Path]
    resumed_from: int = 0


def check_team_overrides(path: Path, env_id: str, hyperparams: Mapping[str, Any]) -> None:
    """
    Check ``-params`` on their own, so that a mistake is blamed on them, not on the teams file: a top-level key must
    be one of the run's, a ``<team>.<key>`` must name a team of the block and a hyperparameter of its algorithm.

    :param path: the teams file
    :param env_id: the env id (its block)
    :param hyperparams: the ``-params`` values
    :raises ConfigError: starting with ``-params``
    """
    run_keys = [key for key in TEAMS_TOP_KEYS if key != "teams"]
    per_team: dict[str, dict[str, Any]] = {}
    for key, value in hyperparams.items():
        team, dot, rest = key.partition(".")
        if dot and rest:
            per_team.setdefault(team, {})[rest] = value
        elif key not in run_keys:
            raise ConfigError(
                f"-params {key}: not a key of a team-training run ({', '.join(run_keys)}); give a team's hyperparameter "
                f"as <team>.{key}"
            )
    if not per_team:
        return
    algos = load_team_hyperparams(path, env_id, ALGOS).algos
    for team, values in per_team.items():
        if team not in algos:
            raise ConfigError(f"-params {team}.*: no team {team!r} in this run; its teams: {', '.join(sorted(algos))}")
        # the learner options (MADDPG's critic_warmup, ...) are checked with the block (sb3_marl.teams.learner_options)
        plain = {key: value for key, value in values.items() if key not in TEAM_KEYS and key not in LEARNER_KEYS}
        check_overrides(plain, f"-params {team}.*", algos[team], ALGOS[algos[team]])


def read_teams_config(args: argparse.Namespace) -> TeamsRun:
    """
    :param args: ``train.py`` arguments with ``--algo teams``
    :return: the block of ``--env`` from ``-conf`` (default ``zoo_configs/teams.yml``), with ``-params`` (``<team>.<key>``
        for one team) and ``--env-kwargs`` applied
    """
    path = Path(args.conf_file) if args.conf_file else default_teams_config()
    overrides: dict[str, Any] = dict(args.hyperparams or {})
    check_team_overrides(path, args.env, overrides)
    if args.env_kwargs:
        overrides["env_kwargs"] = dict(args.env_kwargs)
    block_kwargs = with_placeholder_discounts(args.env, overrides.get("env_kwargs") or {})  # the teams' gamma is read next
    return load_team_hyperparams(path, args.env, ALGOS, team_names=env_teams(args.env, block_kwargs), overrides=overrides)


def check_team_resume(args: argparse.Namespace, config: TeamsRun, resume_dir: Path, env_name: str) -> None:
    """
    ``--resume``: before any file of the run folder is touched, the horizon asked for (``-n``, else the config's) must
    be the run's: its ``args.yml``'s ``-n`` and its latest valid checkpoint's (as the single-model resume,
    :func:`~sb3_marl.cli.run_inputs.check_resume`).

    :param args: the arguments
    :param config: the run's configuration
    :param resume_dir: the run folder
    :param env_name: the env id as a file stem
    :raises RunInputError: one line naming the two horizons and the fix
    """
    from sb3_marl.cli.run_inputs import RunInputError, check_resume
    from sb3_marl.safe_yaml import read_yaml_file

    saved_args = resume_dir / env_name / "args.yml"
    if saved_args.is_file():
        saved = read_yaml_file(saved_args, what="run arguments file")
        saved_n = saved.get("n_timesteps") if isinstance(saved, dict) else None
        if isinstance(saved_n, int) and not isinstance(saved_n, bool) and saved_n != args.n_timesteps:
            raise RunInputError(
                f"--resume {resume_dir}: -n {args.n_timesteps} differs from the run's -n {saved_n} ({saved_args}): "
                f"resume it with -n {saved_n} (or without -n), or start a new run"
            )
    horizon = args.n_timesteps if args.n_timesteps > 0 else config.n_timesteps
    source = "-n" if args.n_timesteps > 0 else "config's n_timesteps"
    first_zip = resume_dir / f"{env_name}_{next(iter(config.teams))}.zip"
    check_resume(resume_dir, horizon, source, first_zip, lambda message: None)  # skipped ones: reported at the load


def _write_run_files(args: argparse.Namespace, config: TeamsRun, save_path: Path, env_name: str) -> None:
    """``<env>/config.yml args.yml command.txt``; a resumed run keeps its config and arguments, and appends the
    command."""
    params_path = save_path / env_name
    params_path.mkdir(parents=True, exist_ok=True)
    command = " ".join(getattr(sys, "orig_argv", sys.argv))
    if getattr(args, "resume", None):
        with (params_path / "command.txt").open("a") as file:
            file.write("\n" + command)
        print(f"Log path: {save_path} (resumed)")
        return
    (params_path / "config.yml").write_text(yaml.safe_dump(config.saved, sort_keys=True))
    (params_path / "args.yml").write_text(yaml.safe_dump(dict(sorted(vars(args).items())), sort_keys=True))
    (params_path / "command.txt").write_text(command)
    print(f"Log path: {save_path}")


def merge_callbacks(
    *groups: Mapping[str, BaseCallback | Sequence[BaseCallback] | None] | None,
) -> dict[str, list[BaseCallback]]:
    """:return: team -> the callbacks of every group, in order"""
    merged: dict[str, list[BaseCallback]] = {}
    for group in groups:
        for team, callbacks in (group or {}).items():
            if callbacks is None:
                continue
            merged.setdefault(team, []).extend([callbacks] if isinstance(callbacks, BaseCallback) else list(callbacks))
    return merged


def team_spec(spec: TeamSpec) -> TeamModelSpec:
    """:return: what :class:`~sb3_marl.teams.TeamTrainer` builds for a team of a team-training block"""
    start, clone, scripted = spec.start, spec.clone, spec.scripted
    return TeamModelSpec(
        ALGOS[spec.algo],
        spec.hyperparams,
        spec.algo,
        start.init_actor_from if start is not None else None,
        (scripted.scripted_policy, scripted.scripted_copies) if scripted is not None else None,
        (clone.clone_policy, clone.clone_steps) if clone is not None else None,
        init_critic=start is not None and start.init_critic,
        **({"clone_gradient_steps": clone.clone_gradient_steps} if clone and clone.clone_gradient_steps else {}),
        frozen=spec.frozen,
    )


def team_specs(config: TeamsRun) -> dict[str, TeamModelSpec]:
    """:return: team -> what :class:`~sb3_marl.teams.TeamTrainer` builds for it, from a team-training block"""
    return {team: team_spec(spec) for team, spec in config.teams.items()}


def report_start(trainer: TeamTrainer, n_envs: int) -> None:
    """Print how each team starts (warm start, clone) and plays (scripted copies, frozen)."""
    for team, start in trainer.warm_starts.items():
        what = "actor and critic" if "critic" in start["modules"] else "actor"
        print(f"{team}: {what} warm-started from {start['path']} ({start['env_id']}, {start['num_timesteps']} steps)")
    for team, clone in trainer.clones.items():
        print(
            f"{team}: actor cloned from the scripted {clone['policy']!r} policy on {clone['samples']} samples "
            f"({clone['steps']} env steps, {clone['gradient_steps']} gradient steps): held-out cross-entropy "
            f"{clone['loss_before']:.3f} -> "
            f"{clone['loss_after']:.3f}, mean L1 to the scripted action {clone['l1_after']:.3f}"
        )
    for team, (policy, copies) in trainer.scripted.items():
        print(f"{team}: the scripted {policy!r} policy plays env copies 0..{copies - 1} of {n_envs}")
    for team in sorted(trainer.frozen):
        print(f"{team}: frozen (its policy plays, its model never learns)")


def run_teams(
    args: argparse.Namespace,
    callbacks: Mapping[str, BaseCallback | Sequence[BaseCallback] | None] | None = None,
    save_path: Path | None = None,
) -> TeamRun:
    """
    Train one model per team and save a zip per team; with ``args.save_freq > 0`` write team checkpoints; with
    ``args.resume`` (a run folder) continue that run from its latest valid checkpoint, in its folder.

    :param args: ``train.py`` arguments (``--algo teams``)
    :param callbacks: team -> callbacks of its model's ``learn`` (after the checkpoint callback)
    :param save_path: the run folder (default: ``args.resume``, else rl-zoo3's ``<log folder>/teams/<env>_<run>``)
    :return: the run
    """
    from sb3_marl.cli.run_files import keep_monitor_file

    config = read_teams_config(args)
    env_name = str(EnvironmentName(args.env))
    resume_dir = Path(args.resume) if getattr(args, "resume", None) else None
    if save_path is None and resume_dir is not None:
        save_path = resume_dir
    if save_path is None:
        log_path = f"{args.log_folder}/{TEAMS_ALGO}/"
        uuid_str = f"_{args.uuid_value}" if getattr(args, "uuid_value", "") else ""
        save_path = Path(log_path) / f"{env_name}_{get_latest_run_id(log_path, EnvironmentName(args.env)) + 1}{uuid_str}"
    if resume_dir is not None:
        check_team_resume(args, config, resume_dir, env_name)
    _write_run_files(args, config, save_path, env_name)
    n_timesteps = args.n_timesteps if args.n_timesteps > 0 else config.n_timesteps
    for team in config.algos:
        print(f"{team}: {config.algos[team]} {yaml.safe_dump(config.saved['teams'][team], default_flow_style=True).strip()}")
    if resume_dir is not None:
        keep_monitor_file(save_path)  # the monitor file of the first part is kept beside the new one
    env = make_vec_env(
        args.env, n_envs=config.n_envs, seed=args.seed, env_kwargs=config.env_kwargs, monitor_dir=str(save_path)
    )
    resumed_from = 0
    if resume_dir is not None:
        trainer, manifest = resume_teams(resume_dir, env, device=args.device, verbose=args.verbose)
        n_timesteps, resumed_from = int(manifest["n_timesteps"]), int(manifest["step"])
        for team, (policy, copies) in config.scripted.items():
            trainer.script(team, policy, copies)
        print(f"Resuming {resume_dir} at {resumed_from} agent-steps ({max(n_timesteps - resumed_from, 0)} to go)")
    else:
        trainer = TeamTrainer(
            env,
            team_specs(config),
            seed=args.seed,
            verbose=args.verbose,
            device=args.device,
            tensorboard_log=args.tensorboard_log or None,
        )
    report_start(trainer, config.n_envs)
    checkpointer = None
    if args.save_freq > 0:
        info = {"env_id": args.env, "seed": args.seed, "hyperparams": config.saved}
        checkpointer = TeamCheckpointer(trainer, save_path, args.save_freq, info=info, verbose=args.verbose)
    try:
        trainer.learn(
            n_timesteps,
            callbacks=merge_callbacks(checkpointer.callbacks() if checkpointer else None, callbacks),
            log_interval=args.log_interval if args.log_interval > 0 else 4,
            reset_num_timesteps=resume_dir is None,
        )
        if checkpointer is not None:
            checkpointer.save_final()
    except KeyboardInterrupt:
        print("train.py: interrupted; saving the models as they are", file=sys.stderr)
    zips = trainer.save(save_path, env_name)
    for team, path in zips.items():
        print(f"Saved {team} model to {path}")
    trainer.close()
    return TeamRun(save_path, env_name, trainer, config, n_timesteps, zips, resumed_from)


#: ``train.py`` flags that team training does not take, with their "not given" value.
UNSUPPORTED_FLAGS = {
    "trained_agent": "",
    "optimize_hyperparameters": False,
    "check_nan": False,
}


def train_teams(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """
    ``train.py --algo teams``: exit 2 on a flag team training does not take and on a config error.

    :param parser: ``train.py``'s parser
    :param args: its arguments
    """
    for flag, unset in UNSUPPORTED_FLAGS.items():
        if getattr(args, flag, unset) not in (unset, None):
            fail(parser, f"--{flag.replace('_', '-')} is not supported with --algo teams (one model per team)")
    if args.eval_freq > 0 and "--eval-freq" in (getattr(sys, "argv", []) or []):
        print("train.py: --eval-freq is not used with --algo teams (evaluate the zips with python -m sb3_marl.evaluate)")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from sb3_marl.cli.run_inputs import RunInputError

    try:
        run_teams(args)
    except RunInputError as err:  # a run folder it cannot resume (a ConfigError, caught first)
        fail(parser, str(err))
    except ConfigError as err:  # bad input: one line, exit 2 (as train.py's single-model path)
        print(f"train.py: config error: {' '.join(str(err).split())}", file=sys.stderr)
        sys.exit(2)
