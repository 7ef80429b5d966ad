"""AVW-PPO: PPO with an auxiliary value head and a wind-guided reward term (seed 001, SPEC 2.4)."""

from __future__ import annotations

import math
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from sb3_marl.avwppo.policies import AuxValue, AVWPolicy, check_aux_value
from sb3_marl.avwppo.wind_bonus import WindBonusWrapper

SelfAVWPPO = TypeVar("SelfAVWPPO", bound="AVWPPO")


class AVWPPO(PPO):
    """
    Auxiliary-value and wind-guided PPO (AVW-PPO) for odor source localization.

    Paper: Li, Yuan, Xie, Guo, Zhang 2025, "Local wind information-inspired AVW-PPO indoor odor source localization
    algorithm", J. Harbin Inst. Technol. 57(8), DOI 10.11918/202410030; the details are SPEC 2.4's.

    Two additions to SB3's PPO, each behind a switch, so that PPO, PPO+AV, PPO+W and AVW-PPO are this one class:

    - ``aux_value`` (``"mean"`` / ``"min"`` / ``"none"``): an auxiliary value head V2 with its own MLP
      (:class:`~sb3_marl.avwppo.policies.AVWPolicy`). The value used for GAE and for bootstrapping at time-outs is
      (V1 + V2) / 2 or min(V1, V2). Both heads regress the same λ-returns R = A + V_old (computed with the combined
      value): loss = L_clip - c_ent H + c_v (MSE(V1, R) + MSE(V2, R)) / 2. ``train/value_loss`` logs V1's MSE and
      ``train/aux_value_loss`` V2's.
    - ``w_wind``: the wind-guided term ``w_wind * h_t * cos(theta_{a_t} - theta_up,t)`` of SPEC 2.3, added to the
      rewards inside rollout collection from the env's infos (``wind``, ``detected``, ``heading``; see
      :mod:`sb3_marl.avwppo.wind_bonus`). It is logged apart (``rollout/wind_bonus``: mean per step,
      ``rollout/wind_bonus_ep``: mean per episode); the episode returns of ``rollout/ep_rew_mean`` stay the task's.
      (The wind half of the observation is the env's ``wind_obs`` option.)

    ``aux_value="none", w_wind=0`` is SB3's PPO: same parameters, same updates, bit for bit for the same seed.

    :param policy: The policy model to use (``"MlpPolicy"`` = :class:`~sb3_marl.avwppo.policies.AVWPolicy`)
    :param env: The environment to learn from (the OdorSource-* VecEnv of ``sb3_marl.make_vec_env``)
    :param aux_value: how the two value heads combine: ``"mean"``, ``"min"`` or ``"none"`` (no auxiliary head)
    :param w_wind: weight of the wind-guided reward term (0: none)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0)
    :param n_steps: The number of steps to run for each environment per update
    :param batch_size: Minibatch size
    :param n_epochs: Number of epoch when optimizing the surrogate loss
    :param gamma: Discount factor
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator
    :param clip_range: Clipping parameter, it can be a function of the current progress remaining (from 1 to 0)
    :param clip_range_vf: Clipping parameter for the value function (each head, around the old combined value);
        ``None``: no clipping
    :param normalize_advantage: Whether to normalize or not the advantage
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE) instead of action noise exploration
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
    :param rollout_buffer_class: Rollout buffer class to use (``None``: SB3's ``RolloutBuffer``)
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation
    :param target_kl: Limit the KL divergence between updates (``None``: no limit)
    :param stats_window_size: Window size for the rollout logging
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (``aux_net_arch``: V2's
        hidden layers, default V1's)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": AVWPolicy}
    policy: AVWPolicy

    def __init__(
        self,
        policy: str | type[AVWPolicy],
        env: GymEnv | str,
        aux_value: AuxValue = "mean",
        w_wind: float = 0.2,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.aux_value = check_aux_value(aux_value)
        if not (isinstance(w_wind, int | float) and math.isfinite(w_wind)):
            raise ValueError(f"w_wind must be a finite number (the wind-guided reward weight), got {w_wind!r}")
        self.w_wind = float(w_wind)
        self._wind_env: WindBonusWrapper | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        given = self.policy_kwargs.get("aux_value", self.aux_value)
        if given != self.aux_value:
            raise ValueError(f"policy_kwargs aux_value={given!r} contradicts aux_value={self.aux_value!r}: set it once")
        # The policy gets aux_value from the algorithm; policy_kwargs stays what the user passed (and the zip records).
        user_policy_kwargs = self.policy_kwargs
        if isinstance(self.policy_class, type) and issubclass(self.policy_class, AVWPolicy):
            self.policy_kwargs = {**user_policy_kwargs, "aux_value": self.aux_value}
        elif self.aux_value != "none":
            raise ValueError(
                f"aux_value={self.aux_value!r} needs AVWPPO's policy (policy='MlpPolicy'), got {self.policy_class}"
            )
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs = user_policy_kwargs

    # ------------------------------------------------------------------------------------------- rollouts
    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        """
        SB3's rollout loop on the env with the wind-guided term added to its rewards (:class:`WindBonusWrapper`);
        the policy's ``forward`` / ``predict_values`` give the combined value, so GAE and the time-out bootstrap use
        it. Records ``rollout/wind_bonus`` and ``rollout/wind_bonus_ep``.
        """
        if self._wind_env is None or self._wind_env.venv is not env:
            self._wind_env = WindBonusWrapper(env, self.w_wind)
        self._wind_env.w_wind = self.w_wind
        self._wind_env.reset_tally()
        done = super().collect_rollouts(self._wind_env, callback, rollout_buffer, n_rollout_steps)
        if self._wind_env.steps:
            self.logger.record("rollout/wind_bonus", self._wind_env.step_mean)
        if self._wind_env.episode_sums:
            self.logger.record("rollout/wind_bonus_ep", float(np.mean(self._wind_env.episode_sums)))
        return done

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_wind_env"]

    # ---------------------------------------------------------------------------------------------- train
    @staticmethod
    def _value_loss(
        returns: th.Tensor, old_values: th.Tensor, v1: th.Tensor, v2: th.Tensor | None, clip_range_vf: float | None
    ) -> tuple[th.Tensor, th.Tensor | None]:
        """
        :return: V1's and V2's MSE to the TD(gae_lambda) returns (V2's ``None`` without the head); with
            ``clip_range_vf`` each head is clipped around the old combined value the returns were built from
        """

        def mse(head: th.Tensor) -> th.Tensor:
            values = head.flatten()
            if clip_range_vf is not None:
                values = old_values + th.clamp(values - old_values, -clip_range_vf, clip_range_vf)
            return F.mse_loss(returns, values)

        return mse(v1), None if v2 is None else mse(v2)

    def train(self) -> None:
        """
        SB3's ``PPO.train`` (2.x), with the auxiliary head's MSE on the same returns averaged into the value loss
        when there is one (SPEC 2.4); with ``aux_value="none"`` it computes exactly what ``PPO.train`` computes.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf: float | None = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        entropy_losses = []
        pg_losses, value_losses, aux_value_losses = [], [], []
        clip_fractions = []

        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = rollout_data.actions.long().flatten()

                v1, v2, log_prob, entropy = self.policy.evaluate_heads(rollout_data.observations, actions)
                advantages = rollout_data.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                ratio = th.exp(log_prob - rollout_data.old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()

                pg_losses.append(policy_loss.item())
                clip_fraction = th.mean((th.abs(ratio - 1) > clip_range).float()).item()
                clip_fractions.append(clip_fraction)

                value_loss, aux_value_loss = self._value_loss(
                    rollout_data.returns, rollout_data.old_values, v1, v2, clip_range_vf
                )
                value_losses.append(value_loss.item())
                if aux_value_loss is not None:
                    aux_value_losses.append(aux_value_loss.item())
                    value_loss = 0.5 * (value_loss + aux_value_loss)  # SPEC 2.4: c_v * (MSE(V1,R) + MSE(V2,R)) / 2

                if entropy is None:
                    entropy_loss = -th.mean(-log_prob)
                else:
                    entropy_loss = -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())

                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss

                with th.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)

                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break

                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()

            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())

        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        if aux_value_losses:
            self.logger.record("train/aux_value_loss", np.mean(aux_value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def learn(
        self: SelfAVWPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "AVWPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAVWPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
