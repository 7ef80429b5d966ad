"""
Policies for VDN: one Q-network shared by the agents, reading the agent's observation plus a one-hot agent id.

Agent ids: a batch of observations is read as VecEnv slots, so row ``i`` belongs to agent ``i % n_agents``
(slot ``i = copy * n_agents + agent``). This covers ``predict`` on a VecEnv's ``(num_envs, *obs_shape)``
observations and the flattened ``(B * n_agents, *obs_shape)`` joint batches of training. Any other batch (one
observation, agents in another order) passes ``agent_ids`` explicitly; a batch whose size is not a multiple of
``n_agents`` without ``agent_ids`` raises. With ``use_agent_id=False`` the network is plain parameter sharing
and reads no id.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn
from torch.nn import functional as F

#: explicit agent index of each row of a batch (an int for a single observation)
AgentIds = int | Sequence[int] | np.ndarray | th.Tensor


class VDNQNetwork(QNetwork):
    """
    Per-agent Q-network of VDN: ``Q(o_j, j, .)``, the MLP reading the extracted features and a one-hot agent id.

    :param observation_space: per-agent observation space
    :param action_space: per-agent action space
    :param features_extractor: features extractor of the observation
    :param features_dim: output size of ``features_extractor`` (the agent id comes on top)
    :param net_arch: hidden layer sizes
    :param activation_fn: activation function
    :param normalize_images: whether to divide image observations by 255
    :param n_agents: agents per env copy (size of the one-hot id)
    :param use_agent_id: append the one-hot agent id to the features (``False``: plain parameter sharing)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_agents: int = 1,
        use_agent_id: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor,
            features_dim,
            net_arch=net_arch,
            activation_fn=activation_fn,
            normalize_images=normalize_images,
        )
        if n_agents < 1:
            raise ValueError(f"VDNQNetwork: n_agents must be >= 1, got {n_agents}")
        self.n_agents = n_agents
        self.use_agent_id = use_agent_id
        if use_agent_id:
            # QNetwork built its MLP on the features alone: rebuild it on [features, one-hot id]
            mlp = create_mlp(features_dim + n_agents, int(self.action_space.n), self.net_arch, self.activation_fn)
            self.q_net = nn.Sequential(*mlp)

    def agent_one_hot(self, batch_size: int, agent_ids: AgentIds | None = None) -> th.Tensor:
        """
        :param batch_size: rows of the batch
        :param agent_ids: agent index of each row (``None``: row ``i`` is agent ``i % n_agents``)
        :return: ``(batch_size, n_agents)`` one-hot agent ids
        """
        if agent_ids is None:
            if batch_size % self.n_agents:
                raise ValueError(
                    f"VDN: cannot infer the agent ids of a batch of {batch_size} observation(s) with n_agents="
                    f"{self.n_agents}. A batch is read as VecEnv slots (row i is agent i % n_agents): pass all "
                    "slots of whole env copies, or give agent_ids=... (e.g. model.predict(obs, agent_ids=[1]))."
                )
            ids = th.arange(batch_size, device=self.device) % self.n_agents
        else:
            ids = th.as_tensor(np.asarray(agent_ids) if not isinstance(agent_ids, th.Tensor) else agent_ids)
            ids = ids.to(self.device).long().reshape(-1)
            if ids.shape[0] != batch_size:
                raise ValueError(f"VDN: got {ids.shape[0]} agent ids for a batch of {batch_size} observations")
            if bool(((ids < 0) | (ids >= self.n_agents)).any()):
                raise ValueError(f"VDN: agent ids must be in [0, {self.n_agents}), got {ids.tolist()}")
        return F.one_hot(ids, self.n_agents)

    def forward(self, obs: PyTorchObs, agent_ids: AgentIds | None = None) -> th.Tensor:
        """
        :param obs: per-agent observations, ``(batch, *obs_shape)``
        :param agent_ids: agent index of each row (``None``: row ``i`` is agent ``i % n_agents``)
        :return: ``(batch, n_actions)`` Q-values
        """
        features = self.extract_features(obs, self.features_extractor)
        if self.use_agent_id:
            one_hot = self.agent_one_hot(features.shape[0], agent_ids).to(features.dtype)
            features = th.cat([features, one_hot], dim=1)
        return self.q_net(features)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True, agent_ids: AgentIds | None = None) -> th.Tensor:
        return self(observation, agent_ids).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dict(n_agents=self.n_agents, use_agent_id=self.use_agent_id))
        return data


class VDNPolicy(DQNPolicy):
    """
    Policy of VDN: a shared per-agent Q-network (and its target) conditioned on a one-hot agent id.

    The algorithm sets ``n_agents`` from the VecEnv's layout; ``use_agent_id`` is a ``policy_kwargs`` option.

    :param observation_space: per-agent observation space
    :param action_space: per-agent action space
    :param lr_schedule: learning rate schedule (could be constant)
    :param net_arch: hidden layer sizes of the Q-network
    :param activation_fn: activation function
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments to pass to the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: the optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: additional keyword arguments, excluding the learning rate, to pass to the optimizer
    :param n_agents: agents per env copy (size of the one-hot id)
    :param use_agent_id: append the one-hot agent id to the features (``False``: plain parameter sharing)
    """

    q_net: VDNQNetwork
    q_net_target: VDNQNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_agents: int = 1,
        use_agent_id: bool = True,
    ) -> None:
        if n_agents < 1:
            raise ValueError(f"VDNPolicy: n_agents must be >= 1, got {n_agents}")
        # set before DQNPolicy.__init__, whose _build() calls make_q_net()
        self.n_agents = n_agents
        self.use_agent_id = use_agent_id
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )

    def make_q_net(self) -> VDNQNetwork:
        # Make sure we always have separate networks for features extractors etc
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return VDNQNetwork(**net_args, n_agents=self.n_agents, use_agent_id=self.use_agent_id).to(self.device)

    def forward(self, obs: PyTorchObs, deterministic: bool = True, agent_ids: AgentIds | None = None) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic, agent_ids=agent_ids)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True, agent_ids: AgentIds | None = None) -> th.Tensor:
        return self.q_net._predict(obs, deterministic=deterministic, agent_ids=agent_ids)

    def joint_q_values(self, observations: th.Tensor, target: bool = False) -> th.Tensor:
        """
        Per-agent Q-values of joint samples.

        :param observations: ``(B, n_agents, *obs_shape)``, agent ``j`` of a copy in column ``j``
        :param target: use the target network
        :return: ``(B, n_agents, n_actions)`` Q-values ``Q(o_j, j, .)``
        """
        batch, n_agents = observations.shape[:2]
        if n_agents != self.n_agents:
            raise ValueError(f"VDN: joint observations have {n_agents} agents, the policy was built for {self.n_agents}")
        q_net = self.q_net_target if target else self.q_net
        flat = observations.reshape(batch * n_agents, *observations.shape[2:])
        agent_ids = th.arange(n_agents, device=observations.device).repeat(batch)
        return q_net(flat, agent_ids).reshape(batch, n_agents, -1)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        agent_ids: AgentIds | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Greedy actions of a batch of per-agent observations.

        :param observation: per-agent observations; a batch is read as VecEnv slots unless ``agent_ids`` is given
        :param state: unused (no recurrent state)
        :param episode_start: unused
        :param deterministic: unused (greedy; exploration lives in ``VDN.predict``)
        :param agent_ids: agent index of each observation (``None``: row ``i`` is agent ``i % n_agents``)
        :return: the actions and ``state``
        """
        if agent_ids is None:
            return super().predict(observation, state, episode_start, deterministic)
        self.set_training_mode(False)
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        with th.no_grad():
            actions = self._predict(obs_tensor, deterministic=deterministic, agent_ids=agent_ids)
        actions_np = actions.cpu().numpy().reshape(-1)
        if not vectorized_env:
            actions_np = actions_np.squeeze(axis=0)
        return actions_np, state

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dict(n_agents=self.n_agents, use_agent_id=self.use_agent_id))
        return data


MlpPolicy = VDNPolicy
