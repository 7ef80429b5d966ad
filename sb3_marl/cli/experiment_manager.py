"""
rl-zoo3's ExperimentManager, hooked for multi-agent PettingZoo envs.

What is kept from rl-zoo3: the flags, the log layout (``logs/<algo>/<env>_<run>/<env>.zip``, ``best_model.zip``,
``evaluations.npz``, ``<env>/config.yml``, ``args.yml``, ``command.txt``), schedules, action noise, VecNormalize,
frame stacking, checkpoints, Optuna search. What is replaced, and why:

- env creation (``create_envs``): a PettingZoo id goes through ``sb3_marl.make_vec_env`` (one slot per agent), not
  ``gym.make``;
- hyperparameter reading (``read_hyperparameters``): our schema-checked safe loader (rl-zoo3 ``eval``s strings);
- callbacks (``create_callbacks``): ``--eval-freq`` and ``--save-freq`` count agent-steps like ``-n``, so they are
  divided by ``copies x agents`` (rl-zoo3 divides by copies only), and evaluation counts episodes per copy;
- saving (``save_trained_model``): the zip gets the scenario metadata member;
- checkpoints (``--save-freq``): :class:`~sb3_marl.checkpoints.AtomicCheckpointCallback` (atomic files, manifest,
  RNG states, counted in agent-steps) instead of SB3's ``CheckpointCallback``; ``--resume RUN_DIR`` continues a run
  in its own folder from its latest valid checkpoint (``learn`` with ``reset_num_timesteps=False``), distinct from
  ``-i ZIP``, rl-zoo3's fine-tuning into a new run folder;
- Optuna (``objective``, ``load_trial``): the trial's evaluation counts episodes per copy and its frequency in
  agent-steps; ``--trial-id K`` (K = 0 included, which rl-zoo3 skips) trains with trial K's params, checked by the
  config schema; samplers for MADDPG, MAPPO and VDN come from :mod:`sb3_marl.hyperparams_opt`;
- the gym-registry lookups (``is_atari`` & co.) answer False: PettingZoo ids are not in gym's registry.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import optuna
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import ProgressBarCallback
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from sb3_marl.checkpoints import AtomicCheckpointCallback
from sb3_marl.cli.action_spaces import action_space_error
from sb3_marl.cli.fine_tune import check_trained_agent_fits, load_trained_agent
from sb3_marl.cli.optuna_trials import load_trial, objective, trial_hyperparams
from sb3_marl.cli.resume_training import check_resume_folder, learn_rest, resume_model
from sb3_marl.cli.run_files import (
    SaveVecNormalizeJsonCallback,
    keep_monitor_file,
    load_vecnormalize_next_to,
    save_run_files,
    write_run_config,
)
from sb3_marl.cli.zoo_overrides import (
    VEC_ENV_KEYS,
    PettingZooIds,
    check_zoo_hyperparams,
    default_config_path,
    preprocess_schedules,
)
from sb3_marl.common.shaping_discount import fill_learner_discounts
from sb3_marl.config import ConfigError, check_batch_size, check_overrides, load_hyperparams
from sb3_marl.evaluation import MultiAgentEvalCallback
from sb3_marl.registry import get_algo
from sb3_marl.vec_env import EnvFactory, make_vec_env
from sb3_marl.vec_env.env_factory import BadEnvKwargsError


class MultiAgentExperimentManager(PettingZooIds, ExperimentManager):
    """
    :param args: parsed ``train.py`` arguments (rl-zoo3's flags plus ``--check-nan``)
    :param stop_if_complete: ``--resume`` of a run that reached its horizon and saved its final zip raises
        :class:`~sb3_marl.cli.run_inputs.RunComplete` before any file is touched (False: the final zip is saved again)
    """

    def __init__(self, args: argparse.Namespace, stop_if_complete: bool = False) -> None:
        uuid_str = f"_{args.uuid_value}" if getattr(args, "uuid_value", "") else ""
        super().__init__(
            args,
            args.algo,
            args.env,
            args.log_folder,
            args.tensorboard_log,
            args.n_timesteps,
            args.eval_freq,
            args.eval_episodes,
            args.save_freq,
            args.hyperparams,
            args.env_kwargs,
            args.eval_env_kwargs,
            args.trained_agent,
            args.optimize_hyperparameters,
            args.storage,
            args.study_name,
            args.n_trials,
            args.max_total_trials,
            args.n_jobs,
            args.sampler,
            args.pruner,
            args.optimization_log_path,
            n_startup_trials=args.n_startup_trials,
            n_evaluations=args.n_evaluations,
            uuid_str=uuid_str,
            seed=args.seed,
            log_interval=args.log_interval,
            save_replay_buffer=args.save_replay_buffer,
            verbose=args.verbose,
            n_eval_envs=args.n_eval_envs,
            no_optim_plots=args.no_optim_plots,
            device=args.device,
            config=str(args.conf_file or default_config_path(args.algo)),
            show_progress=args.progress,
            trial_id=args.trial_id,
        )
        self.env_id: str = args.env
        self.check_nan: bool = bool(getattr(args, "check_nan", False))
        self.unsafe_load: bool = bool(getattr(args, "unsafe_load", False))
        self.ma_vec_env_kwargs: dict[str, Any] = {}
        self._n_agents: int | None = None
        #: ``--resume RUN_DIR``: continue that run in its own folder (rl-zoo3 would open a new ``<env>_<N+1>``).
        self.resume_dir: str | None = getattr(args, "resume", None) or None
        self.resume_remaining = 0
        self.stop_if_complete = stop_if_complete
        self._reported: set[str] = set()
        self._new_folder = False
        self.checkpoint_info: dict[str, Any] = {"env_id": self.env_id, "seed": self.seed}
        if self.resume_dir is not None:
            self.save_path = str(Path(self.resume_dir))
            self.params_path = f"{self.save_path}/{self.env_name}"
            self.continue_training = True  # setup_experiment then calls _load_pretrained_agent

    def setup_experiment(self) -> tuple[BaseAlgorithm, dict[str, Any]] | None:
        """rl-zoo3's; an algorithm that does not support the env's action space is a :class:`ConfigError` naming the
        env option that fixes it (SB3 asserts), and the new run folder it leaves is removed (also when the env refuses
        its env_kwargs)."""
        try:
            return super().setup_experiment()
        except BadEnvKwargsError:
            if self._new_folder:
                shutil.rmtree(self.save_path, ignore_errors=True)
            raise
        except AssertionError as err:
            error = action_space_error(err, self.algo, self.env_id, self.env_kwargs)
            if error is None:
                raise
            if self._new_folder:
                shutil.rmtree(self.save_path, ignore_errors=True)
            raise error from None

    # ------------------------------------------------------------------------------------------ config
    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """:return: hyperparameters (typed) and their plain-data copy for ``config.yml``"""
        print(f"Loading hyperparameters from: {self.config}")
        algo_class = get_algo(self.algo)
        overrides: dict[str, Any] = {}
        if self.storage and self.study_name and self.trial_id is not None:
            overrides.update(trial_hyperparams(self.algo, self.storage, self.study_name, self.trial_id))
        if self.custom_hyperparams:  # checked on their own first, so that a mistake is blamed on -params, not the file
            check_overrides(self.custom_hyperparams, "-params", self.algo, algo_class)
            overrides.update(self.custom_hyperparams)
        if self.env_kwargs:
            overrides["env_kwargs"] = self.env_kwargs
        hyperparams, saved = load_hyperparams(self.config, self.algo, self.env_id, algo_class=algo_class, overrides=overrides)
        where = "--env-kwargs" if self.env_kwargs else f"{self.config}: env_kwargs"
        filled = fill_learner_discounts(self.env_id, hyperparams, algo_class, where, ConfigError)
        if filled is not None:  # shaping discounts are the learner's gamma (sb3_marl.common.shaping_discount)
            hyperparams["env_kwargs"] = saved["env_kwargs"] = filled
            self.env_kwargs = dict(filled) if self.env_kwargs else self.env_kwargs
        if self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = dict(hyperparams.get("env_kwargs", {}))
        if self.verbose > 0:
            print(f"Hyperparameters: {saved}")
        self.checkpoint_info["hyperparams"] = saved
        return hyperparams, saved

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        """:return: the trial's params or hyperparameters (:func:`sb3_marl.cli.optuna_trials.load_trial`)"""
        return load_trial(self.algo, storage, study_name, trial_id, convert)

    def objective(self, trial: optuna.Trial) -> float:
        """:return: the trial's last mean evaluation return (:func:`sb3_marl.cli.optuna_trials.objective`)"""
        return objective(self, trial, self.n_agents)

    @staticmethod
    def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
        """:return: rl-zoo3's, keeping the schedules the config schema built (see ``zoo_overrides.preprocess_schedules``)"""
        return preprocess_schedules(hyperparams)

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        """
        rl-zoo3's, after the multi-agent VecEnv keys are taken out. rl-zoo3 ``eval``s a string under the keys of
        :data:`~sb3_marl.cli.zoo_overrides.EVALUATED_KEYS` and imports what a dotted ``policy`` and the keys of
        :data:`~sb3_marl.cli.zoo_overrides.IMPORTED_KEYS` name: the config schema already makes them data, and any
        that would still reach ``eval`` or an import is refused here, before ``super()``.
        """
        check_zoo_hyperparams(hyperparams, self.algo)
        self.ma_vec_env_kwargs = {key: hyperparams.pop(key) for key in VEC_ENV_KEYS if key in hyperparams}
        processed = super()._preprocess_hyperparams(hyperparams)
        algo_kwargs = processed[0]
        if "n_steps" in algo_kwargs and "batch_size" in algo_kwargs:
            # SB3 only warns when minibatches do not divide the rollout; one rollout is n_steps x copies x agents.
            check_batch_size(algo_kwargs, int(algo_kwargs["n_steps"]) * self.n_envs * self.n_agents, path=self.config)
        return processed

    @property
    def n_agents(self) -> int:
        """Agents per env copy (read from one env instance)."""
        if self._n_agents is None:
            env = EnvFactory(self.env_id, self.env_kwargs)()
            self._n_agents = len(env.possible_agents)
            env.close()
        return self._n_agents

    # -------------------------------------------------------------------------------------------- envs
    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        """
        :param n_envs: number of env copies
        :param eval_env: build the evaluation env (no monitor file, no reward normalization)
        :param no_log: write no monitor file
        :return: the multi-agent VecEnv, wrapped as the config asks
        """
        log_dir = None if eval_env or no_log else self.save_path
        if log_dir is not None:
            os.makedirs(log_dir, exist_ok=True)
            if self.resume_dir is not None:
                keep_monitor_file(Path(log_dir))
        env: VecEnv = make_vec_env(
            self.env_id,
            n_envs=n_envs,
            seed=self.seed + (10_000 if eval_env else 0),
            env_kwargs=self.eval_env_kwargs if eval_env else self.env_kwargs,
            monitor_dir=log_dir,
            check_nan=self.check_nan and not eval_env,
            num_cpus=self.num_cpus(n_envs),
            pad_observations=bool(self.ma_vec_env_kwargs.get("pad_observations", False)),
            agent_indicator=self.ma_vec_env_kwargs.get("agent_indicator"),
            agent_death=str(self.ma_vec_env_kwargs.get("agent_death", "error")),
        )
        env = self._maybe_normalize(env, eval_env)
        if self.frame_stack is not None:
            env = VecFrameStack(env, self.frame_stack)
        return env

    def num_cpus(self, n_envs: int) -> int:
        """:return: worker processes for ``n_envs`` copies: ``--vec-env subproc`` one per copy, ``dummy`` none, else the
        config's ``num_cpus``"""
        vec_env = getattr(self.args, "vec_env", None)
        if vec_env == "subproc":
            return n_envs
        if vec_env == "dummy":
            return 0
        return int(self.ma_vec_env_kwargs.get("num_cpus", 0))

    # --------------------------------------------------------------------------------------- callbacks
    def create_callbacks(self) -> None:
        """Progress bar, checkpoints and evaluation, with frequencies in agent-steps."""
        slots = max(self.n_envs * self.n_agents, 1)
        if self.show_progress:
            self.callbacks.append(ProgressBarCallback())
        if self.save_freq > 0:  # in agent-steps: the callback counts num_timesteps, not env.step() calls
            self.callbacks.append(
                AtomicCheckpointCallback(
                    self.save_path,
                    save_freq=self.save_freq,
                    save_replay_buffer=self.save_replay_buffer,
                    info=self.checkpoint_info,
                    verbose=self.verbose,
                )
            )
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            self.eval_freq = max(self.eval_freq // slots, 1)
            if self.verbose > 0:
                print("Creating test environment")
            self.callbacks.append(
                MultiAgentEvalCallback(
                    self.create_envs(self.n_eval_envs, eval_env=True),
                    callback_on_new_best=SaveVecNormalizeJsonCallback(save_freq=1, save_path=self.params_path),
                    best_model_save_path=self.save_path,
                    n_eval_episodes=self.n_eval_episodes,
                    log_path=self.save_path,
                    eval_freq=self.eval_freq,
                    deterministic=self.deterministic_eval,
                )
            )

    # ---------------------------------------------------------------------------------------- resuming
    def report_checkpoint(self, message: str) -> None:
        """Print a skipped checkpoint's message once on stderr (the run folder is checked before and at the load)."""
        if message not in self._reported:
            self._reported.add(message)
            print(f"train.py: warning: {message}", file=sys.stderr)

    def create_log_folder(self) -> None:
        """rl-zoo3's; for ``--resume``, first the run folder's checks (:func:`~sb3_marl.cli.run_inputs.check_resume`),
        before any of its files is touched: the hyperparameters are read, so the run's horizon is known."""
        if self.resume_dir is not None:
            source = "args.yml n_timesteps" if int(self.args.n_timesteps) > 0 else "config's n_timesteps"
            final_zip = Path(self.save_path) / f"{self.env_name}.zip"
            check_resume_folder(
                self.resume_dir, self.n_timesteps, source, final_zip, self.report_checkpoint, self.stop_if_complete
            )
        elif self.continue_training:  # -i ZIP: refuse a zip of another algorithm or scenario before the new folder
            check_trained_agent_fits(self.trained_agent, self.algo, lambda: self.create_envs(1, no_log=True))
        self._new_folder = self.resume_dir is None and not os.path.exists(self.save_path)
        super().create_log_folder()

    # ---------------------------------------------------------------------------------------- training
    def learn(self, model: BaseAlgorithm) -> None:
        """
        rl-zoo3's ``learn``; a resumed run trains only the rest of its horizon, its schedules continuing
        (:func:`~sb3_marl.cli.resume_training.learn_rest`).

        :param model: the model (from ``setup_experiment``)
        """
        if self.resume_dir is None:
            super().learn(model)
            return
        learn_rest(model, self.resume_remaining, self.callbacks, self.log_interval)

    # ------------------------------------------------------------------------------------------ saving
    def _save_config(self, saved_hyperparams: dict[str, Any]) -> None:
        """Write ``config.yml``, ``args.yml`` and ``command.txt`` as plain YAML (rl-zoo3 dumps OrderedDicts, which
        only its unsafe loader reads back)."""
        write_run_config(self.params_path, saved_hyperparams, self.args, resumed=self.resume_dir is not None)
        print(f"Log path: {self.save_path}" + (" (resumed)" if self.resume_dir is not None else ""))

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        """Save the zip (with metadata), the replay buffer and VecNormalize statistics if any."""
        print(f"Saving to {self.save_path}")
        save_run_files(model, self.save_path, self.params_path, self.env_name, self.save_replay_buffer, bool(self.normalize))

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        """
        rl-zoo3's, except that the statistics saved next to ``-i ZIP`` are read from ``vecnormalize.json``; a
        ``vecnormalize.pkl`` there is unpickled only with ``--unsafe-load``.
        """
        loaded = load_vecnormalize_next_to(
            self.trained_agent, self.env_name, env, self.normalize_kwargs, eval_env, self.unsafe_load
        )
        if loaded is not None:
            return loaded
        return super()._maybe_normalize(env, eval_env)

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        """
        ``--resume RUN_DIR``: the run's latest valid checkpoint that loads, with its counters, buffer, statistics and
        RNG states (:func:`sb3_marl.checkpoints.resume_run`), and the evaluation history up to it. ``-i ZIP``:
        fine-tune from saved weights (rl-zoo3 semantics), after checking the algorithm and the scenario.

        :raises RunInputError: for a zip or checkpoint that is refused, damaged or does not fit the env
        """
        if self.resume_dir is not None:
            model, self.resume_remaining = resume_model(
                self.resume_dir, env, self.n_timesteps, self.device, self.verbose, self.report_checkpoint, self.callbacks
            )
            return model
        return load_trained_agent(
            self.trained_agent,
            self.algo,
            env,
            hyperparams,
            device=self.device,
            seed=self.seed,
            tensorboard_log=self.tensorboard_log,
            verbose=self.verbose,
            unsafe=self.unsafe_load,
            truncate_last_trajectory=self.truncate_last_trajectory,
        )
