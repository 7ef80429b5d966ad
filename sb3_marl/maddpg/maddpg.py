"""MADDPG (and the papers' DDPG) as an SB3 off-policy algorithm over the multi-agent VecEnv."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_marl.common.joint_replay_buffer import JointReplayBuffer, JointSamples
from sb3_marl.common.opponent_critic import critic_opponents, env_opponents
from sb3_marl.maddpg.actor_terms import ActorTerm, terms_from_configs
from sb3_marl.maddpg.fused_step import FusedStep
from sb3_marl.maddpg.policies import MADDPGPolicy, MlpPolicy, gumbel_softmax
from sb3_marl.maddpg.threads import IntraOpThreads
from sb3_marl.vec_env.layout import EnvLayout, layout_of
from sb3_marl.vec_env.team_vec_env import EXECUTED_ACTION_KEY

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")


class MADDPG(OffPolicyAlgorithm):
    """
    Multi-Agent Deep Deterministic Policy Gradient (Lowe et al. 2017, https://arxiv.org/abs/1706.02275), as in
    openai/maddpg and seed 002 (Algorithms 1-2): one actor shared by the agents acts on its own observation and
    outputs a softmax over the 5-way simplex action, explored with Gumbel-softmax samples; a critic per agent (one
    network with an agent id) sees the joint observations and actions of the agent's copy (eq. 22) and is trained on
    that agent's reward. ``local_critic=True`` gives the papers' DDPG: ``Q(o_j, a_j)``. Differences from SB3's
    DDPG/TD3: joint samples (``JointReplayBuffer``), the actor's action replaces only its own slot of the joint action,
    softmax outputs instead of tanh (no action rescaling), and the actor-logit regularizer of openai/maddpg.

    In team training (a ``TeamVecEnv`` of a two-team env, ``sb3_marl.teams``) the centralized critic also sees the
    other team's observations and actions (SPEC B12, :mod:`sb3_marl.common.opponent_critic`): ``n_opponents`` is read
    from the env. The
    opponents' next actions in the critic target come from ``opponent_policy`` (set by the team trainer: the other
    model's target actor if it is a MADDPG, as in openai/maddpg, else its deterministic policy); without one (a zip
    trained further on its own) the buffer's opponent actions stand in.

    Extra parts of the actor loss are :attr:`actor_terms` (:mod:`sb3_marl.maddpg.actor_terms`: the active-agent mask,
    Q-filtered cloning); :attr:`actor_learning_starts` delays the actor's updates past ``learning_starts`` (a critic
    warm-up: the team trainer's ``critic_warmup``).

    :param policy: the policy model (``MlpPolicy``)
    :param env: a multi-agent VecEnv from ``sb3_marl.make_vec_env``
    :param learning_rate: learning rate of actor and critic (Table 1: 0.01)
    :param buffer_size: replay buffer size, in agent transitions
    :param learning_starts: agent-steps collected with uniform random actions before learning
    :param batch_size: joint samples (copy-steps) per gradient step (Table 1: 1024)
    :param tau: soft target update coefficient (0.01, i.e. rho = 0.99)
    :param gamma: discount factor (Table 1: 0.95)
    :param train_freq: update every ``train_freq`` env steps (openai/maddpg: 100), or ``(n, "episode")``
    :param gradient_steps: gradient steps per update
    :param action_noise: not used (exploration is Gumbel-softmax); must be ``None``
    :param replay_buffer_class: must be ``None`` or a ``JointReplayBuffer`` subclass
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: SB3's memory-saving replay buffer variant
    :param local_critic: the papers' DDPG: each agent's critic sees only its own observation and action
    :param max_grad_norm: gradient norm clipping of actor and critic (openai/maddpg: 0.5)
    :param actor_logits_reg: weight of ``mean(logits^2)`` in the actor loss (openai/maddpg: 1e-3)
    :param critic_sees_opponents: in team training, the centralized critic also sees the other team's observations
        and actions (SPEC B12); ``False`` keeps the critic of a single-team run (the other team only through the
        agents' observations), whose weights a saved single-team model can then provide (``teams.<team>.init_critic``)
    :param actor_terms: extra parts of the actor loss (:class:`~sb3_marl.maddpg.actor_terms.ActorTerm`); none: the
        papers' loss
    :param learner_threads: intra-op threads of the hand-written gradient passes, with the one-thread numbers
        (:mod:`sb3_marl.maddpg.threads`; not saved with the model). 2 only where nothing else runs on the cores
        (``-params learner_threads:2``: the 5v3 zoo config trains about 1.4x faster); beside other processes it is
        many times slower (the threads wait for a core at every operation)
    :param stats_window_size: episodes averaged in the rollout logs
    :param tensorboard_log: tensorboard folder
    :param policy_kwargs: keyword arguments of the policy (``net_arch``, ``activation_fn``, ...)
    :param verbose: verbosity
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks now
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    env_layout: ClassVar[EnvLayout] = "joint"
    policy: MADDPGPolicy
    replay_buffer: JointReplayBuffer
    #: intra-op threads of the gradient passes (zips saved before the option have none: 1)
    learner_threads: int = 1

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-2,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 1024,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 100,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        local_critic: bool = False,
        max_grad_norm: float = 0.5,
        actor_logits_reg: float = 1e-3,
        critic_sees_opponents: bool = True,
        actor_terms: Sequence[ActorTerm] = (),
        learner_threads: int = 1,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if action_noise is not None:
            raise ValueError("MADDPG explores with Gumbel-softmax samples of its actor: leave action_noise=None")
        if replay_buffer_class is not None and not issubclass(replay_buffer_class, JointReplayBuffer):
            raise ValueError("MADDPG learns from joint samples: replay_buffer_class must be a JointReplayBuffer")
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class or JointReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
            support_multi_env=True,
        )
        self.local_critic = local_critic
        self.max_grad_norm = max_grad_norm
        self.actor_logits_reg = actor_logits_reg
        bad = [term for term in actor_terms if not isinstance(term, ActorTerm)]
        if bad:
            raise ValueError(f"actor_terms must be ActorTerm objects (sb3_marl.maddpg.actor_terms), got {bad!r}")
        #: extra parts of the actor loss (saved as :attr:`actor_term_configs`)
        self.actor_terms: list[ActorTerm] = list(actor_terms)
        #: the terms as plain data, as a zip records them (written by :meth:`save`, read by :meth:`_setup_model`)
        self.actor_term_configs: list[dict[str, Any]] = []
        #: agent-steps before the actor (and its target) start learning; the critic learns from ``learning_starts``
        #: (a critic warm-up, for an actor copied from another run whose new critic must first learn its values)
        self.actor_learning_starts = 0
        IntraOpThreads(learner_threads)  # checks the value
        self.learner_threads = learner_threads
        self.n_agents: int = layout_of(self.env, "MADDPG").n_agents if self.env is not None else 1
        self.critic_sees_opponents = bool(critic_sees_opponents)
        self.n_opponents: int = 0 if local_critic else critic_opponents(self.env, self.critic_sees_opponents)
        #: the other team's next actions for the critic target: ``next opponent obs (B, K, d) -> actions (B, K, a)``
        self.opponent_policy: Callable[[th.Tensor], th.Tensor] | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.actor_term_configs and not self.actor_terms:  # a loaded zip's terms
            self.actor_terms = terms_from_configs(self.actor_term_configs)
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_agents": self.n_agents}
        self.policy_kwargs = {**self.policy_kwargs, "n_agents": self.n_agents, "local_critic": self.local_critic}
        for term in self.actor_terms:
            self.replay_buffer_kwargs.update(term.buffer_kwargs)
        if self.n_opponents:
            self.replay_buffer_kwargs["n_opponents"] = self.n_opponents
            self.policy_kwargs["n_opponents"] = self.n_opponents
        super()._setup_model()

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """Attach an env; it must have the agent count the model was built for."""
        layout_of(env, "MADDPG", self.n_agents)
        given = env_opponents(env)
        if self.n_opponents and given != self.n_opponents:
            raise ValueError(
                f"this MADDPG critic sees {self.n_opponents} opponents per copy (team training); the env has {given}: "
                "attach a TeamVecEnv of the same two-team scenario (sb3_marl.vec_env.team_vec_env)"
            )
        super().set_env(env, force_reset)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Uniform random actions during warm-up, then Gumbel-softmax samples; stored unscaled (the simplex)."""
        if self.num_timesteps < learning_starts:
            action = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            action, _ = self.predict(self._last_obs, deterministic=False)
        return action, action

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's, but a slot whose action the env replaced (``executed_action``: a scripted policy played this team
        there, :meth:`~sb3_marl.vec_env.team_vec_env.JointStepper.script`) stores the executed action (off-policy
        data of that policy) rather than the one this model chose."""
        replaced = [(i, info[EXECUTED_ACTION_KEY]) for i, info in enumerate(infos) if EXECUTED_ACTION_KEY in info]
        if replaced:
            buffer_action = np.array(buffer_action, copy=True)
            for i, action in replaced:
                buffer_action[i] = action
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        """
        Critic: ``y_j = r_j + gamma (1 - d_j) Q'_j(o', a')`` with ``a'_k`` Gumbel-softmax samples of the target actor.
        Actor: maximize ``Q_j(o, a_1..pi(o_j)..a_N)`` with the agent's own action from its (Gumbel-softmax) policy,
        plus ``actor_logits_reg * mean(logits^2)`` (means weighted by the :attr:`actor_terms` that weight them) and
        the terms' own losses. Polyak updates of both targets. The actor learns from :attr:`actor_learning_starts` on.

        The gradients come from :class:`~sb3_marl.maddpg.fused_step.FusedStep` (the same numbers as autograd's, in
        reused buffers) when it supports the networks and every term; else from :meth:`_train_autograd`.
        """
        fused = self._fused_step()
        if fused is None:
            self._train_autograd(gradient_steps, batch_size)
            return
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.policy.actor_optimizer, self.policy.critic_optimizer])
        actor_losses, critic_losses, q_values = [], [], []
        threads = IntraOpThreads(self.learner_threads)
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample_joint(batch_size, env=self._vec_normalize_env)
            with threads:
                critic_loss, q_value = fused.critic_gradients(data, self.gamma, partial(self._opponent_next_actions, data))
            fused.update("critic", self.max_grad_norm, self.tau)
            critic_losses.append(critic_loss.item())
            q_values.append(q_value.item())
            if self.num_timesteps < self.actor_learning_starts:
                continue
            weights = self._actor_weights(data)
            with threads:
                actor_loss = fused.actor_gradients(data, self.actor_logits_reg, weights)
            fused.update("actor", self.max_grad_norm, self.tau)
            actor_losses.append(actor_loss.item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        self.logger.record("train/q_value", float(np.mean(q_values)))

    def _fused_step(self) -> FusedStep | None:
        """:return: the hand-written gradient step of this policy (built once), ``None`` where it does not apply"""
        if not all(term.fused for term in self.actor_terms) or not FusedStep.supports(self.policy):
            return None
        fused = getattr(self, "_fused", None)
        if fused is None or not fused.built_for(self.policy):
            fused = self._fused = FusedStep(self.policy)
        return fused

    def _train_autograd(self, gradient_steps: int, batch_size: int = 1024) -> None:
        """:meth:`train` with autograd's gradients (terms or networks that ``FusedStep`` does not know)."""
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.policy.actor_optimizer, self.policy.critic_optimizer])
        actor_losses, critic_losses, q_values = [], [], []
        term_logs: dict[str, list[float]] = {}
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample_joint(batch_size, env=self._vec_normalize_env)
            opp_obs, opp_actions = data.opponent_observations, data.opponent_actions
            with th.no_grad():
                next_actions = gumbel_softmax(self.policy.actor_target(data.next_observations))
                opp_next_actions = self._opponent_next_actions(data)
                next_q = self.policy.critic_target(
                    data.next_observations, next_actions, data.opponent_next_observations, opp_next_actions
                )
                target = data.rewards + (1 - data.dones) * self.gamma * next_q
            current_q = self.policy.critic(data.observations, data.actions, opp_obs, opp_actions)
            critic_loss = F.mse_loss(current_q, target)
            self.policy.critic_optimizer.zero_grad()
            critic_loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.critic.parameters(), self.max_grad_norm)
            self.policy.critic_optimizer.step()

            polyak_update(self.policy.critic.parameters(), self.policy.critic_target.parameters(), self.tau)
            critic_losses.append(critic_loss.item())
            q_values.append(current_q.mean().item())
            if self.num_timesteps < self.actor_learning_starts:
                continue

            logits = self.policy.actor(data.observations)
            own = gumbel_softmax(logits)
            actor_q = self.policy.critic.own_action_q(data.observations, data.actions, own, opp_obs, opp_actions)
            weight = self._actor_weights(data)
            if weight is not None:
                actor_loss = -(actor_q * weight).sum() + self.actor_logits_reg * ((logits**2).mean(-1) * weight).sum()
            else:
                actor_loss = -actor_q.mean() + self.actor_logits_reg * (logits**2).mean()
            for term in self.actor_terms:
                extra = term.loss(self.policy, data, logits, weight)
                if extra is not None:
                    actor_loss = actor_loss + extra[0]
                    for name, value in extra[1].items():
                        term_logs.setdefault(name, []).append(value)
            self.policy.actor_optimizer.zero_grad()
            actor_loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.actor.parameters(), self.max_grad_norm)
            self.policy.actor_optimizer.step()

            polyak_update(self.policy.actor.parameters(), self.policy.actor_target.parameters(), self.tau)
            actor_losses.append(actor_loss.item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        for name, values in term_logs.items():
            self.logger.record(f"train/{name}", float(np.mean(values)))
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        self.logger.record("train/q_value", float(np.mean(q_values)))

    def _actor_weights(self, data: JointSamples) -> th.Tensor | None:
        """:return: ``(B, N)`` weights of the actor loss's means from the first term that gives them (None: the mean)"""
        for term in self.actor_terms:
            weights = term.weights(data)
            if weights is not None:
                return weights
        return None

    def target_actions(self, observations: th.Tensor) -> th.Tensor:
        """:return: ``(..., a)`` Gumbel-softmax samples of the target actor at ``(..., d)`` observations"""
        return gumbel_softmax(self.policy.actor_target(observations))

    @property
    def deterministic_action(self) -> str:
        """The policy's deterministic action (``softmax`` / ``argmax`` of the logits)."""
        return self.policy.deterministic_action

    @deterministic_action.setter
    def deterministic_action(self, value: str) -> None:
        self.policy.deterministic_action = value

    def _opponent_next_actions(self, data: JointSamples) -> th.Tensor | None:
        """:return: the other team's actions at the next observations (``None`` without opponents)"""
        if data.opponent_next_observations is None:
            return None
        if self.opponent_policy is None:
            return data.opponent_actions
        return self.opponent_policy(data.opponent_next_observations).to(data.opponent_next_observations.dtype)

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 4,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        """SB3's off-policy ``learn`` (``total_timesteps`` in agent-steps)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's ``save``, with the :attr:`actor_terms` as plain data (:attr:`actor_term_configs`)."""
        self.actor_term_configs = [term.config() for term in self.actor_terms]
        super().save(path, exclude=exclude, include=include)

    def _excluded_save_params(self) -> list[str]:
        # learner_threads is a choice of the machine a run is on, not of the model
        extra = ["replay_buffer", "opponent_policy", "actor_terms", "_fused", "learner_threads"]
        return [*super()._excluded_save_params(), *extra]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []
