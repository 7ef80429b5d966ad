"""
Policy of MAPPO: a decentralized actor on the agent's own observation and a centralized critic on the joint
observation of its env copy plus a one-hot agent id (Yu et al. 2022, "centralized value function" inputs).

The policy reads two kinds of rows (``d``: per-agent observation size, ``N``: agents per copy):

- **own rows** ``o_j`` (width ``d``): what the VecEnv gives and all a deployed agent has; the actor acts on them
  (``predict``), the critic cannot evaluate them;
- **rollout rows** ``[o_j | o_1 .. o_N | onehot(j)]`` (width ``d + N * d + N``, built by :func:`joint_observations`):
  the actor reads the first ``d`` columns, the critic the others. MAPPO collects and trains on these rows.

In team training (SPEC B12: every critic sees both teams) the critic also reads the ``K`` agents of the other team at
the same step: rollout rows ``[o_j | o_1 .. o_N | p_1 .. p_K | onehot(j)]`` (width ``d + (N + K) * d + N``), with
``p_k`` the opponents' observations in the shared env's agent order (``n_opponents = K``).

The two widths always differ, so one input tells which kind it is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import get_device, obs_as_tensor
from torch import nn


def joint_observations(observations: np.ndarray, n_agents: int, opponent_obs: np.ndarray | None = None) -> np.ndarray:
    """
    The rollout rows of one VecEnv step: slot ``i = copy * N + j`` gets ``[o_i | o_(copy,0) .. o_(copy,N-1) | onehot(j)]``,
    or with ``opponent_obs`` ``[o_i | o_(copy,0) .. o_(copy,N-1) | p_(copy,0) .. p_(copy,K-1) | onehot(j)]``.

    :param observations: ``(num_envs, d)``: one step of every slot, in slot order
    :param n_agents: agents per copy ``N``
    :param opponent_obs: ``(n_copies, K, d)``: the other team's observations at the same step (team training), or None
    :return: ``(num_envs, d + (N + K) * d + N)`` float32 rows (``K = 0`` without ``opponent_obs``)
    """
    obs = np.asarray(observations, dtype=np.float32)
    if obs.ndim != 2 or n_agents < 1 or obs.shape[0] % n_agents:
        raise ValueError(
            f"joint_observations needs (num_envs, d) observations of whole copies (num_envs a multiple of "
            f"n_agents={n_agents}, slot = copy * n_agents + agent), got shape {obs.shape}"
        )
    num_envs, dim = obs.shape
    n_copies = num_envs // n_agents
    blocks = [obs.reshape(n_copies, n_agents * dim)]
    if opponent_obs is not None:
        opp = np.asarray(opponent_obs, dtype=np.float32)
        if opp.ndim != 3 or opp.shape[0] != n_copies or opp.shape[2] != dim:
            raise ValueError(
                f"joint_observations needs the opponents' observations as (n_copies={n_copies}, n_opponents, d={dim}), "
                f"got shape {opp.shape}"
            )
        blocks.append(opp.reshape(n_copies, -1))
    per_copy = np.concatenate(blocks, axis=1)
    joint = np.repeat(per_copy[:, None, :], n_agents, axis=1).reshape(num_envs, per_copy.shape[1])
    ids = np.tile(np.eye(n_agents, dtype=np.float32), (n_copies, 1))
    return np.concatenate([obs, joint, ids], axis=1)


def critic_observation_space(observation_space: spaces.Box, n_agents: int, n_opponents: int = 0) -> spaces.Box:
    """:return: the critic's input space: ``N`` own-team then ``K`` opponent observations, then a one-hot of ``N``"""
    low = np.concatenate([np.tile(observation_space.low, n_agents + n_opponents), np.zeros(n_agents)])
    high = np.concatenate([np.tile(observation_space.high, n_agents + n_opponents), np.ones(n_agents)])
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def rollout_observation_space(observation_space: spaces.Box, n_agents: int, n_opponents: int = 0) -> spaces.Box:
    """:return: the space of the rollout rows ``[own | joint | (opponents) | id]`` (what MAPPO's rollout buffer stores)"""
    critic = critic_observation_space(observation_space, n_agents, n_opponents)
    low = np.concatenate([observation_space.low.astype(np.float32), critic.low])
    high = np.concatenate([observation_space.high.astype(np.float32), critic.high])
    return spaces.Box(low, high, dtype=np.float32)


class ColumnsExtractor(BaseFeaturesExtractor):
    """
    Columns ``[start, start + width)`` of flat observation rows, fed to an inner features extractor.

    :param inner: features extractor built on the space of the selected columns
    :param start: first column
    :param accepted_widths: input widths this extractor may receive (others raise ``ValueError``)
    :param what: what the columns are, for the error message
    """

    def __init__(self, inner: BaseFeaturesExtractor, start: int, accepted_widths: tuple[int, ...], what: str) -> None:
        super().__init__(inner._observation_space, inner.features_dim)
        self.inner = inner
        self.start = start
        self.stop = start + get_flattened_obs_dim(inner._observation_space)
        self.accepted_widths = accepted_widths
        self.what = what

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """:return: the inner extractor's features of the selected columns"""
        width = observations.shape[-1]
        if not th.jit.is_tracing() and width not in self.accepted_widths:  # (ONNX export traces with a fixed width)
            raise ValueError(
                f"the {self.what} reads rows of width {' or '.join(map(str, self.accepted_widths))}, got width {width}. "
                "Rollout rows [own | joint observation of the copy | agent one-hot] come from "
                "sb3_marl.mappo.joint_observations(obs, n_agents[, opponent_obs]); own rows are the VecEnv's observations."
            )
        return self.inner(observations[..., self.start : self.stop])


class CentralizedMlpExtractor(MlpExtractor):
    """
    SB3's ``MlpExtractor`` whose value network has its own input size (the critic's features).

    :param feature_dim: size of the actor's features
    :param critic_feature_dim: size of the critic's features
    :param net_arch: hidden layers, shared spec (list) or ``dict(pi=[...], vf=[...])``
    :param activation_fn: activation
    :param device: torch device
    """

    def __init__(
        self,
        feature_dim: int,
        critic_feature_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        device: th.device | str = "auto",
    ) -> None:
        super().__init__(feature_dim, net_arch, activation_fn, device)
        vf_arch = list(net_arch.get("vf", [])) if isinstance(net_arch, dict) else list(net_arch)
        self.value_net = nn.Sequential(*create_mlp(critic_feature_dim, 0, vf_arch, activation_fn)).to(get_device(device))
        self.latent_dim_vf = vf_arch[-1] if vf_arch else critic_feature_dim


class MAPPOPolicy(ActorCriticPolicy):
    """
    Actor-critic policy with a decentralized actor and a centralized critic (see the module docstring for the rows).

    :param observation_space: per-agent observation space (a flat Box)
    :param action_space: per-agent action space
    :param lr_schedule: learning rate schedule
    :param n_agents: agents per env copy ``N`` (the critic reads ``(N + K) * d + N`` inputs)
    :param n_opponents: agents of the other team per copy ``K`` that the critic sees too (team training, SPEC B12;
        0: the critic sees its own team only)
    :param kwargs: ``ActorCriticPolicy``'s keyword arguments (``net_arch``, ``activation_fn``, ``ortho_init``,
        ``features_extractor_class`` ...). The features extractor class is built twice, on the own observation for
        the actor and on the joint observation + id for the critic: the two never share it.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        n_agents: int = 1,
        n_opponents: int = 0,
        **kwargs: Any,
    ) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"MAPPO concatenates the agents' observations for its critic and needs flat Box observations, "
                f"got {observation_space}: flatten them (e.g. a FlattenObservation wrapper on the PettingZoo env)"
            )
        if n_agents < 1:
            raise ValueError(f"MAPPOPolicy needs n_agents >= 1 (agents per env copy), got {n_agents}")
        if n_opponents < 0:
            raise ValueError(f"MAPPOPolicy needs n_opponents >= 0 (the other team's agents per copy), got {n_opponents}")
        if kwargs.pop("share_features_extractor", False):
            raise ValueError(
                "MAPPOPolicy: the actor and the critic read different columns, share_features_extractor must be False"
            )
        # Set before super().__init__: ActorCriticPolicy builds the networks there (_build_mlp_extractor below).
        self.n_agents = n_agents
        self.n_opponents = n_opponents
        self.own_dim = int(observation_space.shape[0])
        self.critic_observation_space = critic_observation_space(observation_space, n_agents, n_opponents)
        self.rollout_observation_space = rollout_observation_space(observation_space, n_agents, n_opponents)
        self.rollout_dim = int(self.rollout_observation_space.shape[0])
        super().__init__(observation_space, action_space, lr_schedule, share_features_extractor=False, **kwargs)

    def _build_mlp_extractor(self) -> None:
        # ActorCriticPolicy._build calls this first, after making the features extractors and before the weight
        # init and the optimizer: the place to give the actor and the critic their columns of the rows.
        self.features_extractor = self.pi_features_extractor = ColumnsExtractor(
            self.features_extractor, 0, (self.own_dim, self.rollout_dim), "actor"
        )
        critic_inner = self.features_extractor_class(self.critic_observation_space, **self.features_extractor_kwargs)
        self.vf_features_extractor = ColumnsExtractor(critic_inner, self.own_dim, (self.rollout_dim,), "centralized critic")
        self.mlp_extractor = CentralizedMlpExtractor(
            self.pi_features_extractor.features_dim,
            self.vf_features_extractor.features_dim,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            device=self.device,
        )

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        """
        :param observation: own rows ``(d,)`` / ``(n, d)`` or rollout rows ``(D,)`` / ``(n, D)``
        :return: the rows as a ``(n, width)`` tensor and whether the input was batched
        """
        if isinstance(observation, np.ndarray) and observation.ndim in (1, 2) and observation.shape[-1] == self.rollout_dim:
            rows = np.array(observation, dtype=np.float32).reshape(-1, self.rollout_dim)
            return obs_as_tensor(rows, self.device), observation.ndim == 2
        return super().obs_to_tensor(observation)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_agents=self.n_agents, n_opponents=self.n_opponents)
        return data


MlpPolicy = MAPPOPolicy
