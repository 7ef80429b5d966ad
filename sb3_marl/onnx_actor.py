"""
The deterministic single-agent actor of a model as a torch module ``obs -> action``, equal to
``model.predict(obs, deterministic=True)[0]``: what :func:`sb3_marl.onnx_export.export_onnx` exports (SB3's export
guide, with the post-processing of ``predict`` inside the module).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from sb3_contrib.qrdqn.policies import QRDQNPolicy
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.distributions import (
    BernoulliDistribution,
    CategoricalDistribution,
    DiagGaussianDistribution,
    Distribution,
    MultiCategoricalDistribution,
    SquashedDiagGaussianDistribution,
    StateDependentNoiseDistribution,
)
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.dqn.policies import DQNPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

#: What the export supports, named in its errors.
SUPPORTED = (
    "PPO and A2C (ActorCriticPolicy: Box, Discrete, MultiDiscrete, MultiBinary actions), DQN, QR-DQN, DDPG, TD3, "
    "SAC, TQC, CrossQ, ARS, and any policy with an onnx_actor() method or an actor with predict_actions(obs)"
)


class ExportError(ValueError):
    """A model (or space) the ONNX export does not support; the message names it and what is supported."""


def _mode(dist: Distribution, raw: th.Tensor) -> th.Tensor:
    """The deterministic action of SB3's distributions (``dist.mode()``), from the action net's output."""
    if isinstance(dist, SquashedDiagGaussianDistribution):
        return th.tanh(raw)
    if isinstance(dist, DiagGaussianDistribution):
        return raw
    if isinstance(dist, StateDependentNoiseDistribution):
        return th.tanh(raw) if dist.bijector is not None else raw
    if isinstance(dist, CategoricalDistribution):
        return th.argmax(raw, dim=1)
    if isinstance(dist, MultiCategoricalDistribution):
        return th.stack([th.argmax(split, dim=1) for split in th.split(raw, list(dist.action_dims), dim=1)], dim=1)
    if isinstance(dist, BernoulliDistribution):
        return th.round(th.sigmoid(raw))
    raise ExportError(f"action distribution {type(dist).__name__} is not supported (supported: {SUPPORTED})")


class _ActorCriticActor(nn.Module):
    """PPO / A2C: features -> actor latent -> action net -> the distribution's mode."""

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: th.Tensor) -> th.Tensor:
        policy = self.policy
        features = policy.pi_features_extractor(preprocess_obs(obs, policy.observation_space, policy.normalize_images))
        latent_pi = policy.mlp_extractor.forward_actor(features)
        return _mode(policy.action_dist, policy.action_net(latent_pi))


class _SquashedGaussianActor(nn.Module):
    """SAC / TQC / CrossQ: the mean of the squashed Gaussian (``actor(obs, deterministic=True)``)."""

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        self.actor: Any = actor  # a duck-typed actor: its methods are not nn.Module's

    def forward(self, obs: th.Tensor) -> th.Tensor:
        mean_actions, _, _ = self.actor.get_action_dist_params(obs)
        return _mode(self.actor.action_dist, mean_actions)


class _PolicyPredict(nn.Module):
    """``policy._predict(obs, deterministic=True)``: DQN, QR-DQN, DDPG / TD3, ARS (no distribution objects)."""

    def __init__(self, policy: BasePolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.policy._predict(obs, deterministic=True)


class _PredictActions(nn.Module):
    """The ``policy.actor.predict_actions(obs)`` protocol."""

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        self.actor: Any = actor  # a duck-typed actor: its methods are not nn.Module's

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.actor.predict_actions(obs)


class _Predict(nn.Module):
    """An actor (obs -> action as ``policy._predict`` returns it) followed by ``BasePolicy.predict``'s post-processing."""

    low: th.Tensor
    high: th.Tensor

    def __init__(self, actor: nn.Module, action_space: spaces.Space, squash_output: bool) -> None:
        super().__init__()
        self.actor = actor
        self.action_shape = tuple(action_space.shape or ())
        self.box = isinstance(action_space, spaces.Box)
        self.squash_output = squash_output
        if isinstance(action_space, spaces.Box):
            self.register_buffer("low", th.as_tensor(np.asarray(action_space.low, dtype=np.float32)))
            self.register_buffer("high", th.as_tensor(np.asarray(action_space.high, dtype=np.float32)))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        actions = self.actor(obs).reshape((-1, *self.action_shape))
        if not self.box:
            return actions
        if self.squash_output:  # policy.unscale_action: [-1, 1] -> [low, high]
            return self.low + (0.5 * (actions + 1.0) * (self.high - self.low))
        return th.minimum(th.maximum(actions, self.low), self.high)  # np.clip(actions, low, high)


def _actor_module(policy: BasePolicy, model_name: str) -> tuple[nn.Module, str]:
    """:return: the actor module (output as ``policy._predict`` deterministic) and a description of what it computes"""
    onnx_actor = getattr(policy, "onnx_actor", None)
    if callable(onnx_actor):
        module = onnx_actor()
        if not isinstance(module, nn.Module):
            raise ExportError(f"{type(policy).__name__}.onnx_actor() returned {type(module).__name__}, expected an nn.Module")
        return module, f"{type(policy).__name__}.onnx_actor()"
    actor = getattr(policy, "actor", None)
    if isinstance(actor, nn.Module) and callable(getattr(actor, "predict_actions", None)):
        return _PredictActions(actor), f"{type(policy).__name__}.actor.predict_actions()"
    if isinstance(policy, RecurrentActorCriticPolicy):
        raise ExportError(
            f"{model_name} ({type(policy).__name__}) is not supported: its actor needs the LSTM states and episode "
            f"starts as inputs besides the observation. Supported: {SUPPORTED}"
        )
    if isinstance(policy, MaskableActorCriticPolicy):
        raise ExportError(
            f"{model_name} ({type(policy).__name__}) is not supported: it chooses among the actions its env's masks "
            "allow, and the exported graph takes observations only (no mask input), so it would take forbidden "
            f"actions. Train with PPO to export, or run it in Python. Supported: {SUPPORTED}"
        )
    if isinstance(policy, ActorCriticPolicy):
        return _ActorCriticActor(policy), "ActorCriticPolicy: mode of the action distribution"
    if isinstance(policy, (DQNPolicy, QRDQNPolicy)):
        return _PolicyPredict(policy), f"{type(policy).__name__}: argmax of the Q-values"
    if isinstance(policy, TD3Policy):
        return _PolicyPredict(policy), "TD3Policy: actor output"
    if isinstance(actor, nn.Module) and callable(getattr(actor, "get_action_dist_params", None)):
        return _SquashedGaussianActor(actor), f"{type(policy).__name__}: squashed mean of the actor"
    if type(policy).__name__ in ("ARSPolicy", "ARSLinearPolicy"):
        return _PolicyPredict(policy), f"{type(policy).__name__}: policy output"
    raise ExportError(f"{model_name} ({type(policy).__name__}) is not supported. Supported: {SUPPORTED}")


def actor_module(model: BaseAlgorithm) -> nn.Module:
    """
    The deterministic single-agent actor of a model as a module ``obs -> action``, equal to
    ``model.predict(obs, deterministic=True)[0]`` (what :func:`export_onnx` exports).

    The actor is found in this order:

    1. ``policy.onnx_actor()``, if the policy has this method: an ``nn.Module`` mapping a float32 observation batch
       (raw, as the env gives it) to the deterministic action as ``policy._predict(obs, deterministic=True)``
       returns it (MADDPG: the softmax probabilities);
    2. else ``policy.actor.predict_actions(obs: Tensor) -> Tensor``, if the policy's ``actor`` has it: same contract;
    3. else the SB3 / sb3-contrib policies: ActorCriticPolicy (PPO, A2C: mean action, argmax for Discrete),
       DQN / QR-DQN (argmax of the Q-values), TD3Policy (DDPG, TD3: actor output), SAC / TQC / CrossQ (squashed
       mean), ARS.

    ``BasePolicy.predict``'s post-processing is appended in every case: for Box actions, unscaling from [-1, 1]
    (``low + 0.5 * (a + 1) * (high - low)``) when ``policy.squash_output``, else clipping to the bounds (a no-op for
    an actor such as MADDPG's, whose actions are already in the bounds).

    :param model: the model
    :return: the module, in eval mode, on the policy's device
    :raises ExportError: for Dict (or other non-Box) observations, RecurrentPPO, MaskablePPO, other policies
    """
    return build_actor(model)[0]


def build_actor(model: BaseAlgorithm) -> tuple[nn.Module, str]:
    """:return: :func:`actor_module` and a description of what it computes"""
    policy = model.policy
    name = type(model).__name__
    obs_space = policy.observation_space
    if isinstance(obs_space, spaces.Dict):
        raise ExportError(
            f"{name} has Dict observations {obs_space}: the exported graph takes one float32 array (batch, obs_dim). "
            "Flatten the observations (gymnasium's FlattenObservation) and retrain."
        )
    if not isinstance(obs_space, spaces.Box):
        raise ExportError(f"{name} has {type(obs_space).__name__} observations: only Box observations are supported")
    core, how = _actor_module(policy, name)
    policy.set_training_mode(False)
    module = _Predict(core, policy.action_space, bool(policy.squash_output)).to(policy.device)
    return module.eval(), how
