"""
Policy of AVW-PPO: SB3's actor-critic plus an auxiliary value head V2 with its own MLP (SPEC 2.4).

The actor and the value head V1 are SB3's ``ActorCriticPolicy`` networks, unchanged. V2 reads the critic's features
(the flattened observation with the default extractor) through a separate MLP of the same architecture as V1's (no
shared layer, its own initial weights). The value the algorithm uses (GAE, time-out bootstrapping, ``predict_values``)
is the combination of the two heads selected by ``aux_value``:

- ``"mean"``: V = (V1 + V2) / 2, the ensemble mean (less error than one estimator);
- ``"min"``: V = min(V1, V2), the TD3-style pessimistic variant;
- ``"none"``: no V2 at all; the policy is then SB3's ``ActorCriticPolicy`` (same modules, same random draws at
  construction, same outputs), so AVW-PPO with ``aux_value="none"`` is plain PPO.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Literal

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

AuxValue = Literal["mean", "min", "none"]
#: Allowed values of ``aux_value``.
AUX_VALUES: tuple[str, ...] = ("mean", "min", "none")


def check_aux_value(aux_value: str) -> str:
    """
    :param aux_value: ``"mean"``, ``"min"`` or ``"none"``
    :return: it
    :raises ValueError: for any other value
    """
    if aux_value not in AUX_VALUES:
        raise ValueError(f"aux_value must be one of {AUX_VALUES} (how the two value heads combine), got {aux_value!r}")
    return aux_value


def combine_values(v1: th.Tensor, v2: th.Tensor | None, aux_value: str) -> th.Tensor:
    """
    :param v1: the main head's values
    :param v2: the auxiliary head's values (``None`` with ``aux_value="none"``)
    :param aux_value: ``"mean"``, ``"min"`` or ``"none"``
    :return: the value used for GAE and bootstrapping
    """
    if v2 is None or aux_value == "none":
        return v1
    if aux_value == "min":
        return th.minimum(v1, v2)
    return 0.5 * (v1 + v2)


class AVWPolicy(ActorCriticPolicy):
    """
    Actor-critic policy with an auxiliary value head (see the module docstring).

    :param observation_space: observation space
    :param action_space: action space
    :param lr_schedule: learning rate schedule
    :param aux_value: ``"mean"``, ``"min"`` or ``"none"`` (AVWPPO passes its own ``aux_value``)
    :param aux_net_arch: hidden layers of V2 (default: those of V1, from ``net_arch``)
    :param kwargs: ``ActorCriticPolicy``'s keyword arguments (``net_arch``, ``activation_fn``, ``ortho_init`` ...)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        aux_value: AuxValue = "mean",
        aux_net_arch: list[int] | None = None,
        **kwargs: Any,
    ) -> None:
        # Set before super().__init__: ActorCriticPolicy builds the networks (and the optimizer) there.
        self.aux_value = check_aux_value(aux_value)
        self.aux_net_arch = None if aux_net_arch is None else [int(n) for n in aux_net_arch]
        self.aux_value_net: nn.Module | None = None
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _value_arch(self) -> list[int]:
        if self.aux_net_arch is not None:
            return self.aux_net_arch
        arch = self.net_arch
        return list(arch.get("vf", [])) if isinstance(arch, dict) else list(arch)

    def _build(self, lr_schedule: Schedule) -> None:
        if self.aux_value != "none":
            # Built before super()._build so that the optimizer there covers its parameters.
            features_dim = self.vf_features_extractor.features_dim
            self.aux_value_net = nn.Sequential(*create_mlp(features_dim, 1, self._value_arch(), self.activation_fn))
        super()._build(lr_schedule)
        if self.aux_value_net is not None and self.ortho_init:
            # SB3's gains: sqrt(2) for the hidden layers, 1 for the value output (as for V1). The draws come after V1's,
            # so the two heads start from different weights.
            layers = [m for m in self.aux_value_net.modules() if isinstance(m, nn.Linear)]
            for layer in layers[:-1]:
                layer.apply(partial(self.init_weights, gain=np.sqrt(2)))
            layers[-1].apply(partial(self.init_weights, gain=1.0))

    # ----------------------------------------------------------------------------------------------- heads
    def _latents(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """:return: the actor's latent, the critic's latent and the critic's features"""
        features = self.extract_features(obs)
        if self.share_features_extractor:
            latent_pi, latent_vf = self.mlp_extractor(features)
            vf_features = features
        else:
            pi_features, vf_features = features
            latent_pi = self.mlp_extractor.forward_actor(pi_features)
            latent_vf = self.mlp_extractor.forward_critic(vf_features)
        return latent_pi, latent_vf, vf_features  # type: ignore[return-value]

    def _aux(self, vf_features: th.Tensor) -> th.Tensor | None:
        return None if self.aux_value_net is None else self.aux_value_net(vf_features)

    def value_heads(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor | None]:
        """
        :param obs: observations (tensor)
        :return: V1 and V2 (``None`` without the auxiliary head), each ``(n, 1)``
        """
        _, latent_vf, vf_features = self._latents(obs)
        return self.value_net(latent_vf), self._aux(vf_features)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        :param obs: observations
        :param deterministic: take the most likely actions
        :return: actions, the combined value (used for GAE) and the actions' log-probabilities
        """
        latent_pi, latent_vf, vf_features = self._latents(obs)
        values = combine_values(self.value_net(latent_vf), self._aux(vf_features), self.aux_value)
        distribution = self._get_action_dist_from_latent(latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        return actions, values, log_prob

    def evaluate_heads(
        self, obs: PyTorchObs, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor | None, th.Tensor, th.Tensor | None]:
        """
        :param obs: observations
        :param actions: actions
        :return: V1, V2 (``None`` without the auxiliary head), the log-likelihood of the actions and the entropy
        """
        latent_pi, latent_vf, vf_features = self._latents(obs)
        distribution = self._get_action_dist_from_latent(latent_pi)
        log_prob = distribution.log_prob(actions)
        v1 = self.value_net(latent_vf)
        return v1, self._aux(vf_features), log_prob, distribution.entropy()

    def evaluate_actions(self, obs: PyTorchObs, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """:return: the combined value, the log-likelihood of the actions and the entropy"""
        v1, v2, log_prob, entropy = self.evaluate_heads(obs, actions)
        return combine_values(v1, v2, self.aux_value), log_prob, entropy

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        """:return: the combined value (what the algorithm bootstraps from)"""
        v1, v2 = self.value_heads(obs)
        return combine_values(v1, v2, self.aux_value)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(aux_value=self.aux_value, aux_net_arch=self.aux_net_arch)
        return data


MlpPolicy = AVWPolicy
