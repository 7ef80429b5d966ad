"""
Atomic checkpoints and exact resumption of a team run (two models learning in one env, :mod:`sb3_marl.teams`).

Layout (the single-model one of :mod:`sb3_marl.checkpoints`, one set of files per team)::

    <run_dir>/checkpoints/step_<N>/attacker_model.zip           each team's model
                                   attacker_replay_buffer.npz   its replay buffer (off-policy models, no pickle)
                                   attacker_vecnormalize.json   its VecNormalize statistics (if normalized)
                                   defender_model.zip ...
                                   manifest.json                written last: the step (agent-steps of the shared
                                                                env), every file's sha256 and size, the horizon, env
                                                                id, seed, hyperparameters, the RNG states, and per
                                                                team its algo, counters, action-space RNG state and
                                                                whether it is frozen (then no replay buffer file)

``N`` counts agent-steps of the shared env, as ``train.py -n`` does. Every file is written with
:func:`sb3_marl.checkpoints.atomic_write`, the manifest last, and the folder is found by
:func:`sb3_marl.checkpoints.latest_valid_checkpoint` like a single model's (it skips a checkpoint whose manifest lists
a missing or corrupted team file).

When: both models must be at the same shared env step, each where it has trained on every step so far and has not
chosen its next actions (a rollout start). The models run in lock-step threads, one at a time
(:class:`~sb3_marl.vec_env.team_vec_env.JointStepper`), and in the ordinary turn order one of them has always chosen
its next actions already when the other reaches its rollout start. So the first team to reach a rollout start at or
after a multiple of ``save_freq`` waits there and hands its turn to the other (:meth:`JointStepper.rendezvous`); when
that one reaches its rollout start at the same step, it writes every team's files and the manifest in one go, while
the first waits, then goes on first (the manifest records it as ``next_team``). If the other cannot get to a rollout
start without a new joint step (an on-policy model in mid-rollout), the meeting fails, the run goes on, and the next
rollout start tries again. All parts of a checkpoint therefore come from one moment, by construction, and the
manifest's counters of each team are checked against the step when it is verified and loaded. The meeting changes the
order in which the two models draw from the global RNGs at checkpoint steps, so a run with ``--save-freq`` is
reproducible for its seed and flags (and equal to itself resumed), not equal to the run without checkpoints.

Python API (``train.py --algo teams --resume RUN_DIR`` uses it)::

    trainer, manifest = resume_teams(run_dir, env)           # env built as the run built it
    trainer.learn(manifest["n_timesteps"], reset_num_timesteps=False, callbacks=TeamCheckpointer(...).callbacks())
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_marl.checkpoints import (
    IncompleteCheckpointError,
    NoValidCheckpointError,
    checkpoints_dir,
    continue_tensorboard,
    finish_checkpoint,
    get_rng_state,
    get_space_states,
    latest_valid_checkpoint,
    load_model_files,
    new_checkpoint_dir,
    set_rng_state,
    set_space_states,
    tensorboard_dir,
    verify_checkpoint,
    write_model_files,
)
from sb3_marl.registry import TEAMS_ALGO
from sb3_marl.teams.team_training import TeamTrainer
from sb3_marl.vec_env.base import MultiAgentVecEnv
from sb3_marl.vec_env.team_vec_env import team_views

__all__ = ["TeamCheckpointCallback", "TeamCheckpointer", "resume_teams", "verify_team_checkpoint"]


def _team_env_steps(trainer: TeamTrainer) -> int:
    """:return: the env steps every team's model has taken in (the same for all, else ValueError)"""
    steps = {team: int(model.num_timesteps) // trainer.views[team].num_envs for team, model in trainer.models.items()}
    if len(set(steps.values())) != 1:
        raise ValueError(f"the team models are at different env steps {steps}: not a consistent checkpoint point")
    return next(iter(steps.values()))


def write_team_checkpoint(
    trainer: TeamTrainer,
    run_dir: str | Path,
    next_team: str,
    info: Mapping[str, Any] | None = None,
    keep: int = 2,
) -> Path:
    """
    Write every team's files and the manifest (see the module docstring). The models must be at one step, each at a
    rollout start (in :class:`TeamCheckpointer`: the last team to reach the meeting writes, while the others wait).

    :param trainer: the team trainer
    :param run_dir: the run folder
    :param next_team: the team that acts first after this point (the writer)
    :param info: recorded in the manifest over the defaults (``env_id``, ``seed``, ``hyperparams``, ...)
    :param keep: complete checkpoints to keep
    :return: the checkpoint folder
    """
    env_steps = _team_env_steps(trainer)
    step = env_steps * trainer.env.num_envs
    path = new_checkpoint_dir(run_dir, step)
    files: dict[str, Path] = {}
    teams: dict[str, Any] = {}
    for team, model in trainer.models.items():
        frozen = team in trainer.frozen  # its replay buffer stays empty
        part = write_model_files(
            model, path, prefix=team, save_replay_buffer=isinstance(model, OffPolicyAlgorithm) and not frozen
        )
        files.update(part)
        teams[team] = {
            "algo": trainer.algos.get(team, type(model).__name__.lower()),
            "num_timesteps": int(model.num_timesteps),
            "n_timesteps": int(model._total_timesteps),
            "n_slots": int(trainer.views[team].num_envs),
            "episode_num": int(model._episode_num),
            "seed": model.seed,
            "tensorboard_dir": tensorboard_dir(model),
            "spaces": get_space_states(model),
            "files": sorted(part),
            "frozen": frozen,
        }
    manifest: dict[str, Any] = {
        "step": step,
        "env_steps": env_steps,
        "n_timesteps": int(trainer.total_timesteps),
        "algo": TEAMS_ALGO,
        "env_id": trainer.env.scenario.get("env_id"),
        "seed": trainer.seed,
        "hyperparams": {},
        "team_order": list(trainer.teams),
        "next_team": next_team,
        "created": time.time(),
        **(info or {}),
        "teams": teams,
        "rng": get_rng_state(),
    }
    return finish_checkpoint(path, run_dir, manifest, files, keep=keep)


def verify_team_checkpoint(path: str | Path) -> dict[str, Any]:
    """
    :param path: a checkpoint folder
    :return: its manifest, once its files verify (:func:`sb3_marl.checkpoints.verify_checkpoint`) and it is a team
        checkpoint whose teams all sit at its step
    :raises IncompleteCheckpointError: when it does not verify, is a single model's or its teams' counters disagree
    """
    manifest = verify_checkpoint(path)
    teams = manifest.get("teams")
    if not isinstance(teams, dict):
        raise IncompleteCheckpointError(
            f"{path} is a single model's checkpoint ({manifest.get('algo')}): resume it with train.py --resume RUN_DIR"
        )
    for team, entry in teams.items():
        if int(entry["num_timesteps"]) != int(manifest["env_steps"]) * int(entry["n_slots"]):
            raise IncompleteCheckpointError(
                f"{path}: the {team} model is at {entry['num_timesteps']} agent-steps, not at the checkpoint's env step "
                f"{manifest['env_steps']} x {entry['n_slots']} slots"
            )
    return manifest


class TeamCheckpointCallback(BaseCallback):
    """
    One team's side of :class:`TeamCheckpointer`: at each rollout start, asks it whether a checkpoint is due.

    :param checkpointer: the run's checkpointer
    :param team: the team whose model this callback runs in
    """

    def __init__(self, checkpointer: TeamCheckpointer, team: str) -> None:
        super().__init__(checkpointer.verbose)
        self.checkpointer = checkpointer
        self.team = team

    def _on_rollout_start(self) -> None:
        self.checkpointer.at_rollout_start(self.team)

    def _on_step(self) -> bool:
        return True


class TeamCheckpointer:
    """
    Team checkpoints every ``save_freq`` agent-steps of the shared env (see the module docstring); give
    :meth:`callbacks` to :meth:`TeamTrainer.learn` and call :meth:`save_final` once it returns.

    :param trainer: the team trainer
    :param run_dir: the run folder (checkpoints go to ``<run_dir>/checkpoints``)
    :param save_freq: agent-steps of the shared env between checkpoints
    :param info: recorded in every manifest (read at each write)
    :param keep: complete checkpoints to keep
    :param verbose: 1: print each checkpoint's path
    """

    def __init__(
        self,
        trainer: TeamTrainer,
        run_dir: str | Path,
        save_freq: int,
        info: dict[str, Any] | None = None,
        keep: int = 2,
        verbose: int = 0,
    ) -> None:
        if save_freq <= 0:
            raise ValueError(f"save_freq must be a positive number of agent-steps, got {save_freq}")
        self.trainer = trainer
        self.run_dir = Path(run_dir)
        self.save_freq = int(save_freq)
        self.info = info if info is not None else {}
        self.keep = keep
        self.verbose = verbose
        self.saved: list[Path] = []
        self.last_saved_step = self._agent_steps()  # a resumed run starts at its checkpoint
        self._next_step = (self.last_saved_step // self.save_freq + 1) * self.save_freq

    def _agent_steps(self) -> int:
        return self.trainer.stepper.n_steps * self.trainer.env.num_envs

    def callbacks(self) -> dict[str, BaseCallback]:
        """:return: team -> its callback, for :meth:`TeamTrainer.learn`"""
        return {team: TeamCheckpointCallback(self, team) for team in self.trainer.teams}

    def at_rollout_start(self, team: str) -> None:
        """
        Called in ``team``'s thread at its model's rollout start: when a checkpoint is due, meet the other team there
        and, as the last to arrive, write it.

        :param team: the team
        """
        step = self._agent_steps()
        if step < self._next_step or step <= self.last_saved_step:
            return
        if self.trainer.stepper.rendezvous(team):
            self._save(team)

    def _save(self, next_team: str) -> None:
        path = write_team_checkpoint(self.trainer, self.run_dir, next_team, info=self.info, keep=self.keep)
        self.saved.append(path)
        self.last_saved_step = self._agent_steps()
        self._next_step = (self.last_saved_step // self.save_freq + 1) * self.save_freq
        if self.verbose >= 1:
            print(f"Saving checkpoint to {path}")

    def save_final(self) -> Path | None:
        """
        After :meth:`TeamTrainer.learn` returned: the checkpoint of the end of training (so that a run killed later,
        e.g. in its final evaluation, resumes with nothing left to train).

        :return: its folder; None when the models ended at different steps (one stopped early) or it exists already
        """
        try:
            step = _team_env_steps(self.trainer) * self.trainer.env.num_envs
        except ValueError as err:
            print(f"no final team checkpoint: {err}")
            return None
        if step <= self.last_saved_step:
            return None
        path = write_team_checkpoint(self.trainer, self.run_dir, self.trainer.teams[0], info=self.info, keep=self.keep)
        self.saved.append(path)
        self.last_saved_step = step
        if self.verbose >= 1:
            print(f"Saving checkpoint to {path}")
        return path


def _joint_obs(trainer: TeamTrainer) -> np.ndarray | None:
    """:return: the shared env's current observations, from the models' last ones (None if a model has none)"""
    obs: np.ndarray | None = None
    for team, model in trainer.models.items():
        # SB3 keeps _last_original_obs up to date only under VecNormalize; else _last_obs is the env's observation
        last = model._last_original_obs if model.get_vec_normalize_env() is not None else model._last_obs
        if not isinstance(last, np.ndarray):
            return None
        own = getattr(model.policy, "own_dim", None)
        if own is not None and last.shape[-1] != own:  # MAPPO keeps rollout rows [own | joint | ... | id]
            last = last[..., :own]
        if obs is None:
            obs = np.zeros((trainer.env.num_envs, *last.shape[1:]), dtype=last.dtype)
        obs[trainer.views[team].slots] = last
    return obs


def resume_teams(
    run_dir: str | Path,
    env: MultiAgentVecEnv,
    *,
    device: th.device | str = "auto",
    force_reset: bool = True,
    verbose: int | None = None,
) -> tuple[TeamTrainer, dict[str, Any]]:
    """
    Continue a team run from its latest valid checkpoint: every team's model (counters, replay buffer, schedules
    over the original horizon), the TensorBoard folders, the step counter and turn order, and last the RNG states.

    :param run_dir: the run folder (holding ``checkpoints/``)
    :param env: the shared env, built as the run built it (same scenario, copies and env kwargs)
    :param device: torch device
    :param force_reset: True for a new env (reset at the next ``learn``, seeded ``seed + step`` so that the resumed
        run does not replay its first episodes); False for the very env the checkpoint was taken in, in its state
        (bit-exact continuation)
    :param verbose: override the recorded verbosity
    :return: the trainer and the checkpoint's manifest; continue with
        ``trainer.learn(manifest["n_timesteps"], reset_num_timesteps=False)``
    :raises NoValidCheckpointError: when no checkpoint of ``run_dir`` verifies
    """
    path = latest_valid_checkpoint(run_dir)
    if path is None:
        raise NoValidCheckpointError(
            f"no valid checkpoint in {checkpoints_dir(run_dir)} (train with --save-freq to write checkpoints, or start "
            "a new run)"
        )
    manifest = verify_team_checkpoint(path)
    order: Sequence[str] = manifest["team_order"]
    if sorted(order) != sorted(env.layout.team_names):
        raise ValueError(f"{path} holds the teams {list(order)}; this env has {list(env.layout.team_names)}")
    views = team_views(env, order)
    extra: dict[str, Any] = {} if verbose is None else {"verbose": verbose}
    models: dict[str, BaseAlgorithm] = {}
    for team in order:
        entry = manifest["teams"][team]
        model = load_model_files(path, manifest, team, env=views[team], device=device, force_reset=force_reset, **extra)
        if int(model.num_timesteps) != int(entry["num_timesteps"]):
            raise IncompleteCheckpointError(
                f"{path}: {team}_model.zip is at {model.num_timesteps} agent-steps, the manifest says {entry['num_timesteps']}"
            )
        model._episode_num = int(entry["episode_num"])
        # The models of one run sample from one action space (the shared env's): share it again, so that their draws
        # interleave as in the run (a loaded zip brings its own copy).
        view_space = views[team].action_space
        if model.action_space == view_space:
            if getattr(model.policy, "action_space", None) is model.action_space:
                model.policy.action_space = view_space
            model.action_space = view_space
        continue_tensorboard(model, entry.get("tensorboard_dir"))
        models[team] = model
    algos = {team: str(manifest["teams"][team]["algo"]) for team in order}
    trainer = TeamTrainer.from_models(
        env, models, views=views, force_reset=force_reset, seed=manifest.get("seed"), algos=algos
    )
    trainer.total_timesteps = int(manifest["n_timesteps"])
    for team in order:
        if manifest["teams"][team].get("frozen"):  # manifests written before frozen teams have no key
            trainer.freeze(team)
    obs = None if force_reset else _joint_obs(trainer)
    trainer.stepper.restore(int(manifest["env_steps"]), str(manifest["next_team"]), obs)
    if force_reset and manifest.get("seed") is not None:
        # load() seeded the env with each model's seed; the episodes after a resume should not repeat the first ones.
        trainer.stepper.seed(int(manifest["seed"]) + int(manifest["step"]))
    set_rng_state(manifest["rng"])  # last: SB3's load() and env.seed() reseed
    for team, model in models.items():
        set_space_states(manifest["teams"][team]["spaces"], model)
    return trainer, manifest
