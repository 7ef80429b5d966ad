"""
``train.py -i ZIP``: fine-tune from saved weights into a new run folder (rl-zoo3's semantics), after checking that the
zip is of the run's algorithm and scenario. The zip is read by :func:`sb3_marl.saving.load` (nothing unpickled unless
``--unsafe-load``) and the replay buffer next to it as ``.npz``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.cli.run_files import load_replay_buffer_next_to
from sb3_marl.cli.run_inputs import LOAD_ERRORS, RunInputError, check_trained_agent, load_error
from sb3_marl.saving import ScenarioMismatchError, check_compatible, load

__all__ = ["check_trained_agent_fits", "load_trained_agent"]


def check_trained_agent_fits(path: str, algo: str, make_env: Callable[[], VecEnv]) -> None:
    """
    Refuse a zip of another algorithm or scenario (before the new run folder is created).

    :param path: the zip of ``-i``
    :param algo: the run's algorithm
    :param make_env: builds one env of the run (closed here)
    :raises RunInputError: naming ``-i`` and the zip
    """
    metadata = check_trained_agent(path, algo)
    if metadata is None:
        return
    env = make_env()
    try:
        check_compatible(metadata, env)
    except ScenarioMismatchError as err:
        raise load_error("-i", path, err) from None
    finally:
        env.close()


def load_trained_agent(
    path: str,
    algo: str,
    env: VecEnv,
    hyperparams: dict[str, Any],
    device: Any,
    seed: int,
    tensorboard_log: str | None,
    verbose: int,
    unsafe: bool,
    truncate_last_trajectory: bool,
) -> BaseAlgorithm:
    """
    :param path: the zip of ``-i``
    :param algo: the run's algorithm
    :param env: the env to train on
    :param hyperparams: the run's hyperparameters (all but the policy's are set on the model)
    :param device: torch device
    :param seed: the run's seed
    :param tensorboard_log: the run's TensorBoard folder
    :param verbose: verbosity
    :param unsafe: ``--unsafe-load``: SB3's pickle-based loaders for the zip and the buffer
    :param truncate_last_trajectory: rl-zoo3's ``--truncate-last-trajectory`` for the replay buffer
    :return: the model, with the replay buffer saved next to the zip
    :raises RunInputError: for a zip that is refused, damaged or does not fit the env
    """
    try:
        metadata = check_trained_agent(path, algo)
        if metadata is not None:
            check_compatible(metadata, env)
        # rl-zoo3's steps, with sb3_marl.load (nothing unpickled unless --unsafe-load) and the buffer as .npz
        print("Loading pretrained agent")
        kwargs = {key: value for key, value in hyperparams.items() if key not in ("policy", "policy_kwargs")}
        model = load(
            path,
            env=env,
            device=str(device),
            unsafe=unsafe,
            algo=algo,
            seed=seed,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            **kwargs,
        )
        load_replay_buffer_next_to(model, path, unsafe, truncate_last_trajectory)
        return model
    except RunInputError:
        raise
    except LOAD_ERRORS as err:
        raise load_error("-i", path, err) from None
