"""``train.py --resume RUN_DIR``: load the run's latest valid checkpoint and train the rest of its horizon."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.checkpoints import resume_run
from sb3_marl.cli.run_inputs import LOAD_ERRORS, RunComplete, RunInputError, check_resume
from sb3_marl.evaluation import MultiAgentEvalCallback

__all__ = ["check_resume_folder", "learn_rest", "load_resumed_model", "resume_model"]


def check_resume_folder(
    resume_dir: str,
    n_timesteps: int,
    horizon_source: str,
    final_zip: Path,
    report: Callable[[str], None],
    stop_if_complete: bool,
) -> None:
    """
    The run folder's checks, before any of its files is touched (:func:`~sb3_marl.cli.run_inputs.check_resume`).

    :param resume_dir: the run folder
    :param n_timesteps: the run's horizon (agent-steps)
    :param horizon_source: where the horizon comes from, for the messages
    :param final_zip: the run's final ``<env>.zip``
    :param report: where skipped checkpoints are reported
    :param stop_if_complete: refuse a run that reached its horizon and saved its final zip
    :raises RunInputError: without a valid checkpoint, or when the checkpoint's horizon is another
    :raises RunComplete: for a complete run, with ``stop_if_complete``
    """
    _, manifest, complete = check_resume(resume_dir, n_timesteps, horizon_source, final_zip, report)
    if complete and stop_if_complete:
        raise RunComplete(
            f"{resume_dir} is complete ({manifest['step']} of {n_timesteps} agent-steps, {final_zip.name} "
            "saved): nothing to resume, no file changed"
        )


def load_resumed_model(
    resume_dir: str, env: VecEnv, n_timesteps: int, device: Any, verbose: int, report: Callable[[str], None]
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """
    :param resume_dir: the run folder
    :param env: the env to train on
    :param n_timesteps: the run's horizon (agent-steps)
    :param device: torch device
    :param verbose: verbosity
    :param report: where skipped checkpoints are reported
    :return: the model of the run's latest checkpoint that loads, and its manifest
    :raises RunInputError: when the env does not fit, no checkpoint loads, or the checkpoint's horizon is another
    """
    try:
        model, manifest = resume_run(resume_dir, env, device=device, verbose=verbose, report=report)
    except LOAD_ERRORS as err:  # the env does not fit the checkpoint (the damaged ones are skipped)
        raise RunInputError(f"--resume {resume_dir}: {' '.join(str(err).split())}") from None
    except FileNotFoundError as err:  # NoValidCheckpointError: every checkpoint failed to load
        raise RunInputError(f"--resume {resume_dir}: {err}") from None
    if int(manifest["n_timesteps"]) != int(n_timesteps):  # an older checkpoint than the one checked first
        raise RunInputError(
            f"--resume {resume_dir}: checkpoint step_{manifest['step']} records a horizon of "
            f"{manifest['n_timesteps']} agent-steps, the run's n_timesteps {n_timesteps}: restore the edited file"
        )
    return model, manifest


def resume_model(
    resume_dir: str,
    env: VecEnv,
    n_timesteps: int,
    device: Any,
    verbose: int,
    report: Callable[[str], None],
    callbacks: list[BaseCallback],
) -> tuple[BaseAlgorithm, int]:
    """
    :func:`load_resumed_model` (the same first parameters), then the evaluation history up to the checkpoint for the
    run's evaluation callbacks (SB3 would start the history, and the best return, over).

    :param callbacks: the run's callbacks
    :return: the model and the agent-steps left to train
    """
    model, manifest = load_resumed_model(resume_dir, env, n_timesteps, device, verbose, report)
    remaining = max(int(n_timesteps) - int(model.num_timesteps), 0)
    print(f"Resuming {resume_dir} at {model.num_timesteps} agent-steps ({remaining} to go)")
    for callback in callbacks:
        if isinstance(callback, MultiAgentEvalCallback):
            callback.restore_history(int(manifest["step"]))
    return model, remaining


def learn_rest(model: BaseAlgorithm, remaining: int, callbacks: list[BaseCallback], log_interval: int) -> None:
    """
    Train the rest of a resumed run: ``model.learn(remaining, reset_num_timesteps=False)`` (rl-zoo3 resets): SB3's
    ``_setup_learn`` then sets the horizon to ``num_timesteps + remaining``, the original one, so
    ``progress_remaining`` (and every schedule) continues from where the run stopped.

    :param model: the resumed model
    :param remaining: agent-steps to train
    :param callbacks: the run's callbacks
    :param log_interval: rl-zoo3's ``--log-interval`` (-1: the algorithm's default; below -1: none)
    """
    kwargs: dict[str, Any] = {}
    if log_interval > -1:
        kwargs["log_interval"] = log_interval
    elif log_interval < -1:
        kwargs["log_interval"] = None
    if callbacks:
        kwargs["callback"] = callbacks
    try:
        if remaining > 0:
            model.learn(remaining, reset_num_timesteps=False, **kwargs)
            if callbacks:  # as rl-zoo3 does (closes the progress bar)
                callbacks[0].on_training_end()
    except KeyboardInterrupt:
        pass
    finally:
        try:
            assert model.env is not None
            model.env.close()
        except EOFError:
            pass
