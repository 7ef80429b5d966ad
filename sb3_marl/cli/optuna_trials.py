"""``train.py``'s Optuna search: the objective of a trial, and reading a study's trials for ``--trial-id`` (JournalStorage
for a ``.log`` path, else RDB).
"""

from __future__ import annotations

import os
from pprint import pprint
from typing import Any

import optuna
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

from sb3_marl.cli.trial_eval import MultiAgentTrialEvalCallback, trial_eval_freq
from sb3_marl.config import ConfigError, check_overrides
from sb3_marl.hyperparams_opt import to_plain
from sb3_marl.registry import get_algo

__all__ = ["load_trial", "objective", "trial_hyperparams"]


def load_trial(algo: str, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
    """
    :param algo: the algorithm (its ``HYPERPARAMS_CONVERTER``)
    :param storage: Optuna storage (a ``.log`` path: JournalStorage; else an RDB URL)
    :param study_name: the study
    :param trial_id: trial number (None: the best trial)
    :param convert: turn the trial's params into hyperparameters with ``HYPERPARAMS_CONVERTER``
    :return: the trial's params or hyperparameters
    :raises ConfigError: when the study, the trial or the algorithm's converter is missing
    """
    if storage.endswith(".log"):
        if not os.path.isfile(storage):
            raise ConfigError(f"--storage {storage}: no such journal file")
        backend = optuna.storages.journal.JournalFileBackend(storage)  # type: ignore[attr-defined]
        optuna_storage: str | optuna.storages.BaseStorage = optuna.storages.JournalStorage(backend)
    else:
        optuna_storage = storage
    try:
        study = optuna.load_study(storage=optuna_storage, study_name=study_name)
    except KeyError as err:
        raise ConfigError(f"--study-name {study_name!r}: no such study in {storage}") from err
    if trial_id is None:
        params = study.best_trial.params
    else:
        trials = {trial.number: trial for trial in study.trials}
        if trial_id not in trials or not trials[trial_id].params:
            sampled = sorted(number for number, trial in trials.items() if trial.params)
            raise ConfigError(f"--trial-id {trial_id}: study {study_name!r} has no such sampled trial; trials: {sampled}")
        params = trials[trial_id].params
    if not convert:
        return params
    if algo not in HYPERPARAMS_CONVERTER:
        raise ConfigError(f"--trial-id: no hyperparameter converter for {algo!r}")
    return HYPERPARAMS_CONVERTER[algo](params)


def trial_hyperparams(algo: str, storage: str, study_name: str, trial_id: int) -> dict[str, Any]:
    """
    ``--trial-id K``: trial K's hyperparameters, as overrides of the config file.

    :param algo: the algorithm
    :param storage: Optuna storage (see :func:`load_trial`)
    :param study_name: the study
    :param trial_id: trial number
    :return: the trial's hyperparameters as plain data (torch classes by name), checked by the config schema
    :raises ConfigError: when the study or the trial is missing, or a value does not fit the algorithm
    """
    print(f"Loading the params of trial {trial_id} of study {study_name!r}")
    trial = to_plain(load_trial(algo, storage, study_name, trial_id))
    check_overrides(trial, f"--trial-id {trial_id} of study {study_name!r}", algo, get_algo(algo))
    return trial


def objective(manager: ExperimentManager, trial: optuna.Trial, n_agents: int) -> float:
    """
    rl-zoo3's objective, with the trial's evaluation on the multi-agent evaluator every ``n_timesteps /
    n_evaluations`` agent-steps (rl-zoo3 builds its own ``TrialEvalCallback`` inside this method, so it is
    rewritten rather than extended; ARS and HER, which the package does not support, are left out).

    :param manager: the experiment manager (its hyperparameters, envs and evaluation settings; the multi-agent one,
        :class:`~sb3_marl.cli.experiment_manager.MultiAgentExperimentManager`, builds the multi-agent envs)
    :param trial: the Optuna trial
    :param n_agents: agents per env copy (one ``env.step()`` call is ``copies x agents`` agent-steps)
    :return: the last mean evaluation return
    :raises optuna.TrialPruned: when the pruner stops the trial or the sampled values make training fail
    """
    if manager.algo not in HYPERPARAMS_SAMPLER:
        raise ConfigError(f"--optimize: no search space for {manager.algo!r}; known: {', '.join(sorted(HYPERPARAMS_SAMPLER))}")
    kwargs = manager._hyperparams.copy()
    extra = {"using_her_replay_buffer": False, "her_kwargs": {}}
    sampled = HYPERPARAMS_SAMPLER[manager.algo](trial, manager.n_actions, manager.n_envs, extra)
    kwargs.update(sampled)
    env = manager.create_envs(manager.n_envs, no_log=True)
    model = get_algo(manager.algo)(
        env=env,
        tensorboard_log=None,
        seed=None,
        verbose=manager.verbose if manager.verbose >= 2 else 0,
        device=manager.device,
        **kwargs,
    )
    eval_env = manager.create_envs(n_envs=manager.n_eval_envs, eval_env=True)
    path = None
    if manager.optimization_log_path is not None:
        path = os.path.join(manager.optimization_log_path, f"trial_{trial.number!s}")
    eval_callback = MultiAgentTrialEvalCallback(
        eval_env,
        trial,
        best_model_save_path=path,
        log_path=path,
        n_eval_episodes=manager.n_eval_episodes,
        eval_freq=trial_eval_freq(manager.n_timesteps, manager.n_evaluations, manager.n_envs, n_agents),
        deterministic=manager.deterministic_eval,
    )
    try:
        model.learn(manager.n_timesteps, callback=eval_callback)  # configs cannot name callbacks (config schema)
    except (AssertionError, ValueError) as err:  # e.g. NaNs from sampled values: prune, as rl-zoo3 does
        print(f"{err}\n============\nSampled hyperparams:")
        pprint(sampled)
        raise optuna.TrialPruned() from err
    finally:
        env.close()
        eval_env.close()
    if eval_callback.is_pruned:
        raise optuna.TrialPruned()
    return float(eval_callback.last_mean_reward)
