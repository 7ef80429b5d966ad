"""
Two teams learning at once in one env (seed 002, Table 3): learned attackers against learned defenders.

Each team has its own model (any algorithm of the package: MADDPG, its DDPG, PPO, MAPPO, A2C, ...) on its own
:class:`~sb3_marl.vec_env.team_vec_env.TeamVecEnv`, a view of the shared multi-agent VecEnv holding only that team's
slots: a model never receives the other team's observations as its own inputs, nor its rewards.

How the two models share the env steps. Each model runs its own, unchanged SB3 ``learn`` loop in a thread; the two
threads never run at the same time: a model runs until its ``env.step`` needs the other team's actions, then hands over
(a turn, :class:`~sb3_marl.vec_env.team_vec_env.JointStepper`), and the joint step happens once both have acted. So the
models advance in lock-step, one env step at a time, and each keeps every rule of its own algorithm: an off-policy
model (MADDPG/DDPG, DQN, SAC, ...) collects ``train_freq`` steps then trains while the other waits; an on-policy model
(PPO, MAPPO, A2C) collects its ``n_steps`` rollout, then updates while the other waits. This was chosen over
re-writing SB3's collection loops for two models (``collect_rollouts`` of both families, with their callbacks, logging,
``learning_starts``, episode bookkeeping): the loops stay SB3's own, any pair of algorithms works, and because only one
thread runs at any time (fixed order: the first team acts first) the global RNGs are drawn in the same order every
time, so a run is reproducible for a seed. If one model's budget ends first (SB3 finishes the current rollout or
``train_freq`` block), its final policy keeps acting (sampling, as in training) until the other ends.

Centralized critics see both teams (SPEC B12, :mod:`sb3_marl.common.opponent_critic`; ``critic_sees_opponents=False``
keeps a critic on its own team): a MADDPG team model gets ``n_opponents`` from its view and stores the other team's
observations and actions with every joint sample; the critic target's opponent next actions come from the other model
(its target actor when it is a MADDPG, as openai/maddpg does, else its deterministic policy). A MAPPO team model's
value function reads the other team's observations at the same step too (its view's ``opponent_observations()``).
VDN has no centralized critic: its team value sums per-agent Q values of the own team.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from sb3_marl.common.joint_actor import JointActorModel
from sb3_marl.maddpg.actor_terms import QFilteredCloning
from sb3_marl.saving import save_model
from sb3_marl.teams.behaviour_cloning import CLONE_GRADIENT_STEPS, clone_scripted_actor, scripted_labeller
from sb3_marl.teams.frozen import play_frozen
from sb3_marl.teams.learner_options import build_team_model
from sb3_marl.teams.team_actors import opponent_actor, sampling_actor
from sb3_marl.teams.warm_start import warm_start_actor
from sb3_marl.vec_env.base import MultiAgentVecEnv
from sb3_marl.vec_env.team_vec_env import JointStepper, TeamTrainingAborted, TeamVecEnv, team_views


@dataclass
class TeamModelSpec:
    """
    :param algo_class: the team's algorithm class
    :param hyperparams: its keyword arguments (``policy`` included, default ``MlpPolicy``), with the learner options
        of a MADDPG/DDPG team (:mod:`sb3_marl.teams.learner_options`)
    :param algo: its ``--algo`` name (for logs)
    :param init_actor_from: a saved zip whose actor (and actor target) weights the freshly built model starts from
        (:mod:`sb3_marl.teams.warm_start`; the critic is not copied unless ``init_critic``)
    :param scripted: ``(policy, copies)``: the env's scripted policy ``policy`` plays this team in the first
        ``copies`` env copies (:meth:`TeamTrainer.script`)
    :param clone: ``(policy, steps)``: the freshly built actor is first fitted to the env's scripted policy ``policy``
        on ``steps`` env steps of data (:mod:`sb3_marl.teams.behaviour_cloning`)
    :param init_critic: copy the critic (and critic target) of ``init_actor_from`` too
    :param clone_gradient_steps: Adam steps of the clone's fit (``clone_gradient_steps``)
    :param frozen: the model plays but never learns (:mod:`sb3_marl.teams.frozen`)
    """

    algo_class: type[BaseAlgorithm]
    hyperparams: dict[str, Any] = field(default_factory=dict)
    algo: str = ""
    init_actor_from: str | Path | None = None
    scripted: tuple[str, int] | None = None
    clone: tuple[str, int] | None = None
    init_critic: bool = False
    clone_gradient_steps: int = CLONE_GRADIENT_STEPS
    frozen: bool = False


class TeamTrainer:
    """
    Models for the teams of one shared env, trained together in lock-step.

    :param env: the shared multi-agent VecEnv (every team's agents), e.g. ``make_vec_env("DefenseAttackTeams-2v2-v0")``
    :param specs: team name -> its model spec; every team of the env needs one. Turn order = the env's team order.
    :param seed: base seed (team ``k`` gets ``seed + k``; the shared env is seeded ``seed``)
    :param verbose: SB3 verbosity of the models
    :param device: torch device
    :param tensorboard_log: tensorboard folder (one sub-run per team)
    """

    def __init__(
        self,
        env: MultiAgentVecEnv,
        specs: Mapping[str, TeamModelSpec],
        seed: int | None = None,
        verbose: int = 0,
        device: str = "auto",
        tensorboard_log: str | None = None,
    ) -> None:
        teams = env.layout.team_names
        unknown = sorted(set(specs) - set(teams))
        missing = [team for team in teams if team not in specs]
        if unknown or missing:
            raise ValueError(
                f"the env's teams are {list(teams)}: "
                + (f"unknown team(s) {unknown}; " if unknown else "")
                + (f"no model for {missing}" if missing else "")
            )
        self.env = env
        self.views: dict[str, TeamVecEnv] = team_views(env, teams)
        first = next(iter(self.views.values()))
        self.stepper: JointStepper = first.stepper
        self.seed = seed
        self.models: dict[str, BaseAlgorithm] = {}
        #: team -> what its warm start copied (:func:`~sb3_marl.teams.warm_start.warm_start_actor`); only when a run
        #: starts: a resumed trainer (:meth:`from_models`) keeps its checkpointed weights
        self.warm_starts: dict[str, dict[str, Any]] = {}
        for k, team in enumerate(teams):
            spec = specs[team]
            kwargs = dict(spec.hyperparams)
            policy = kwargs.pop("policy", "MlpPolicy")
            self.models[team] = build_team_model(
                spec.algo_class,
                policy,
                self.views[team],
                kwargs,
                seed=None if seed is None else seed + k,
                verbose=verbose,
                device=device,
                tensorboard_log=tensorboard_log,
            )
            if spec.init_actor_from is not None:
                self.warm_starts[team] = warm_start_actor(
                    self.models[team], spec.init_actor_from, team, self.views[team], copy_critic=spec.init_critic
                )
        #: team -> what its behaviour cloning did (:func:`~sb3_marl.teams.behaviour_cloning.clone_scripted_actor`); only
        #: when a run starts, after every warm start (the other team plays its warm-started model in the data)
        self.clones: dict[str, dict[str, Any]] = {}
        for team, spec in specs.items():
            if spec.clone is not None:
                self.clones[team] = self._clone(team, *spec.clone, gradient_steps=spec.clone_gradient_steps)
        self.algos = {team: spec.algo or spec.algo_class.__name__.lower() for team, spec in specs.items()}
        #: the horizon of the last ``learn`` (agent-steps of the shared env)
        self.total_timesteps = 0
        self.wire_opponents()
        #: team -> ``(scripted policy, copies)`` of :meth:`script`
        self.scripted: dict[str, tuple[str, int]] = {}
        for team, spec in specs.items():
            if spec.scripted is not None:
                self.script(team, *spec.scripted)
        #: the teams whose model plays but never learns (:meth:`freeze`)
        self.frozen: set[str] = {team for team, spec in specs.items() if spec.frozen}

    def _clone(self, team: str, policy: str, steps: int, gradient_steps: int) -> dict[str, Any]:
        """Fit ``team``'s actor to a scripted policy, on a fresh copy of the shared env (no monitor file)."""
        from sb3_marl.vec_env import make_vec_env

        scenario = dict(getattr(self.env, "scenario", {}) or {})
        if not scenario.get("env_id"):
            raise ValueError(f"clone_policy of the {team} team needs an env made by sb3_marl.make_vec_env (an env id)")
        data_env = make_vec_env(
            scenario["env_id"],
            n_envs=self.env.layout.n_copies,
            env_kwargs=dict(scenario.get("env_kwargs") or {}),
            **dict(scenario.get("vec_env_kwargs") or {}),
        )
        with th.random.fork_rng(devices=[]):  # the fit draws minibatches: keep the run's torch stream
            return clone_scripted_actor(self.models, data_env, team, policy, steps, self.seed, gradient_steps)

    def script(self, team: str, policy: str, copies: int) -> None:
        """
        Opponent mixing: the env's scripted policy ``policy`` (e.g. ``rule`` attackers of the defense game) plays
        ``team`` in the first ``copies`` env copies, its model in the others. The other team keeps meeting the scripted
        opponents while it learns against the learned ones (as league training keeps fixed opponents in the pool).

        The team's model stores the executed scripted actions there (off-policy data; so only a MADDPG/DDPG team
        model can be scripted), and the other team's critic sees them as the opponents' actions. Its critic target
        takes the opponents' next actions from the team's model in every copy (the replay buffer does not record the
        copy), an approximation in the scripted copies. The training episodes of both teams include those copies.

        :param team: the scripted team
        :param policy: a scripted policy of the env (``reference_policies`` of its class)
        :param copies: env copies it plays (the first ones), at least 1 and below ``n_copies``
        :raises ValueError: for another algorithm, an unknown policy or a bad count
        """
        from sb3_marl.evaluation import reference_policy  # imports the envs' registry

        model = self.models[team]
        if not isinstance(model, JointActorModel):
            raise ValueError(
                f"scripted_copies of the {team} team need a MADDPG/DDPG model, which stores the executed scripted "
                f"actions in its replay buffer; its model is a {type(model).__name__}: remove scripted_copies"
            )
        scripted = reference_policy(self.env, policy)
        self.stepper.script(
            team, range(int(copies)), lambda obs: np.asarray(scripted(obs, None, np.zeros(len(obs), dtype=bool))[0])
        )
        self.scripted[team] = (policy, int(copies))

    def freeze(self, team: str) -> None:
        """
        From the next :meth:`learn` on, ``team``'s model plays (its policy collects, its counters and callbacks run)
        but never learns (:func:`~sb3_marl.teams.frozen.play_frozen`).

        :param team: the team
        """
        if team not in self.models:
            raise ValueError(f"unknown team {team!r}; the teams are {list(self.teams)}")
        self.frozen.add(team)

    @classmethod
    def from_models(
        cls,
        env: MultiAgentVecEnv,
        models: Mapping[str, BaseAlgorithm],
        *,
        views: Mapping[str, TeamVecEnv] | None = None,
        force_reset: bool = True,
        seed: int | None = None,
        algos: Mapping[str, str] | None = None,
    ) -> TeamTrainer:
        """
        Team training of models that exist already (e.g. loaded zips): each gets its team's view of ``env``.

        :param env: the shared env
        :param models: team -> model
        :param views: the views of ``env`` to use (default: new ones, :func:`team_views`)
        :param force_reset: reset the env at the next ``learn`` (False: the models' last observations are the env's
            current ones, as after a resume in the same process)
        :param seed: the run's base seed
        :param algos: team -> ``--algo`` name (for logs; default: the class names)
        :return: the trainer
        """
        trainer = cls.__new__(cls)
        trainer.env = env
        trainer.views = dict(views) if views is not None else team_views(env, env.layout.team_names)
        trainer.stepper = next(iter(trainer.views.values())).stepper
        trainer.seed = seed
        trainer.total_timesteps = 0
        trainer.warm_starts = {}  # the models exist already: nothing is warm-started
        trainer.clones = {}  # nor cloned
        trainer.models = {}
        for team in trainer.stepper.teams:
            model = models[team]
            if model.get_env() is not trainer.views[team]:
                model.set_env(trainer.views[team], force_reset=force_reset)
            trainer.models[team] = model
        names = dict(algos or {})
        trainer.algos = {team: names.get(team, type(model).__name__.lower()) for team, model in trainer.models.items()}
        trainer.wire_opponents()
        trainer.scripted = {}  # a resumed run scripts its copies again: script()
        trainer.frozen = set()  # and freezes its frozen teams again: freeze()
        return trainer

    @property
    def teams(self) -> tuple[str, ...]:
        """Team names, in turn order."""
        return self.stepper.teams

    def wire_opponents(self) -> None:
        """Give every MADDPG team model the other team's policy for its critic target, and its Q-filtered cloning
        terms the labels of their scripted policy (the env's scripted actions for its observations)."""
        for team, model in self.models.items():
            if not isinstance(model, JointActorModel):
                continue
            if model.n_opponents:
                others = [other for other in self.teams if other != team]
                if len(others) != 1:
                    raise ValueError("a MADDPG team critic sees exactly one other team")
                model.opponent_policy = opponent_actor(self.models[others[0]])
            for term in getattr(model, "actor_terms", ()):
                if isinstance(term, QFilteredCloning):
                    term.labeller = scripted_labeller(self.env, team, term.policy)

    def env_steps(self, agent_steps: int) -> int:
        """:return: env steps (steps of all copies at once) that make ``agent_steps`` of the shared env"""
        return max(1, math.ceil(agent_steps / self.env.num_envs))

    def _budgets(self, steps: int, reset_num_timesteps: bool) -> dict[str, int]:
        """:return: team -> agent-steps its ``learn`` runs (a team with none left is finished: its policy acts)"""
        budgets = {}
        for team in self.teams:
            model = self.models[team]
            budgets[team] = steps * self.views[team].num_envs - (0 if reset_num_timesteps else int(model.num_timesteps))
            if budgets[team] <= 0:  # a resumed team whose horizon is reached
                self.stepper.finish(team, sampling_actor(model))
        return budgets

    def learn(
        self,
        total_timesteps: int,
        callbacks: Mapping[str, BaseCallback | Sequence[BaseCallback] | None] | None = None,
        log_interval: int = 4,
        progress_bar: bool = False,
        reset_num_timesteps: bool = True,
    ) -> TeamTrainer:
        """
        Train every team for the same number of env steps.

        :param total_timesteps: agent-steps of the shared env (all agents of all copies; e.g. 4 copies x 4 agents x
            40 steps = 640 per episode round); each model's own ``num_timesteps`` counts its team's slots only
        :param callbacks: team -> SB3 callback(s) of that model's ``learn``
        :param log_interval: SB3's ``log_interval`` of each model
        :param progress_bar: SB3's progress bar on the first team's model
        :param reset_num_timesteps: False to continue a resumed run: ``total_timesteps`` is then the run's original
            horizon, each model learns the rest of it (``learn(rest, reset_num_timesteps=False)``, so its schedules
            continue over the original horizon) and the env is not reseeded
        :return: self
        """
        steps = self.env_steps(total_timesteps)
        self.total_timesteps = int(total_timesteps)
        if self.seed is not None and reset_num_timesteps:
            self.stepper.seed(self.seed)
        budgets = self._budgets(steps, reset_num_timesteps)
        errors: dict[str, BaseException] = {}
        threads = []
        for k, team in enumerate(self.teams):
            if budgets[team] <= 0:
                continue
            model, view = self.models[team], self.views[team]
            callback = (callbacks or {}).get(team)

            def run(
                team: str = team,
                model: BaseAlgorithm = model,
                view: TeamVecEnv = view,
                callback: Any = callback,
                first: bool = k == 0,
            ) -> None:
                try:
                    self.stepper.wait_turn(team)
                    learn = partial(play_frozen, model) if team in self.frozen else model.learn
                    learn(
                        budgets[team],
                        callback=list(callback) if isinstance(callback, list | tuple) else callback,
                        reset_num_timesteps=reset_num_timesteps,
                        log_interval=log_interval,
                        tb_log_name=f"{self.algos.get(team, 'model')}_{team}",
                        progress_bar=progress_bar and first,
                    )
                except BaseException as err:  # re-raised in the calling thread
                    errors[team] = err
                    self.stepper.abort(err)
                else:
                    self.stepper.finish(team, sampling_actor(model))

            threads.append(threading.Thread(target=run, name=f"team-{team}", daemon=True))
        for thread in threads:
            thread.start()
        try:
            for thread in threads:
                while thread.is_alive():
                    thread.join(timeout=0.5)
        except KeyboardInterrupt:
            self.stepper.abort(KeyboardInterrupt())
            for thread in threads:
                thread.join()
            raise
        primary = [err for err in errors.values() if not isinstance(err, TeamTrainingAborted)]
        if primary:
            raise primary[0]
        if errors:
            raise next(iter(errors.values()))
        return self

    def save(self, folder: str | Path, name: str) -> dict[str, Path]:
        """
        One zip per team: ``<folder>/<name>_<team>.zip``, each loadable alone with ``sb3_marl.load``.

        :param folder: the run folder
        :param name: the file stem (rl-zoo's env name, e.g. ``DefenseAttackTeams-5v3-v0``)
        :return: team -> zip path
        """
        Path(folder).mkdir(parents=True, exist_ok=True)
        return {
            team: save_model(model, Path(folder) / f"{name}_{team}", env=self.views[team])
            for team, model in self.models.items()
        }

    def close(self) -> None:
        """Close every view (and so the shared env)."""
        for view in self.views.values():
            view.close()
