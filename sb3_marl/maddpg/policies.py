"""Policy of MADDPG: a shared actor over one agent's observation, and a (centralized or local) critic."""

from __future__ import annotations

import copy
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn


def gumbel_softmax(logits: th.Tensor) -> th.Tensor:
    """
    openai/maddpg's ``SoftCategoricalPd.sample``: ``softmax(logits - log(-log U))``, U ~ Uniform(0, 1), temperature 1
    (differentiable in the logits).

    :param logits: ``(..., k)``
    :return: a sample on the simplex
    """
    uniform = th.rand_like(logits).clamp_(1e-10, 1.0 - 1e-7)
    return th.softmax(logits - th.log(-th.log(uniform)), dim=-1)


class SoftmaxActor(nn.Module):
    """Observation -> probabilities on the simplex (what ONNX export and deployment run)."""

    def __init__(self, logits_net: nn.Module) -> None:
        super().__init__()
        self.logits_net = logits_net

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """:return: ``softmax(logits)``, the deterministic action"""
        return th.softmax(self.logits_net(obs), dim=-1)


class ArgmaxActor(nn.Module):
    """Observation -> the one-hot action of the largest logit (the mode of the actor's categorical policy)."""

    def __init__(self, logits_net: nn.Module) -> None:
        super().__init__()
        self.logits_net = logits_net

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """:return: :func:`argmax_action` of the logits"""
        return argmax_action(self.logits_net(obs))


def argmax_action(logits: th.Tensor) -> th.Tensor:
    """:return: one-hot of ``argmax(logits)`` (ties, of measure zero, give several ones; the env renormalizes)"""
    return (logits == logits.max(dim=-1, keepdim=True).values).to(logits.dtype)


#: Deterministic actions of the MADDPG actor: ``softmax(logits)`` (SPEC 0.2's evaluation) or the one-hot of the
#: largest logit.
DETERMINISTIC_ACTIONS: dict[str, type[nn.Module]] = {"softmax": SoftmaxActor, "argmax": ArgmaxActor}


class MADDPGCritic(nn.Module):
    """
    Q-network. Centralized: ``Q_j(o_1..o_N, a_1..a_N, onehot(j))`` (MADDPG, eq. 22); local: ``Q(o_j, a_j)`` (DDPG).
    With ``n_opponents = K`` (team training, SPEC B12) the centralized input also holds the other team's K
    observations and actions: ``Q_j(o_1..o_N, o'_1..o'_K, a_1..a_N, a'_1..a'_K, onehot(j))``.

    :param obs_dim: per-agent observation size
    :param action_dim: per-agent action size
    :param n_agents: agents per copy (of the own team)
    :param net_arch: hidden layers
    :param activation_fn: activation
    :param local: local critic (DDPG)
    :param n_opponents: agents of the other team per copy that the centralized critic sees too
    """

    agent_ids: th.Tensor

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        n_agents: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        local: bool,
        n_opponents: int = 0,
    ) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.local = local
        self.n_opponents = 0 if local else n_opponents
        width = n_agents + self.n_opponents
        in_dim = obs_dim + action_dim if local else width * (obs_dim + action_dim) + n_agents
        self.q_net = nn.Sequential(*create_mlp(in_dim, 1, net_arch, activation_fn))
        self.register_buffer("agent_ids", th.eye(n_agents), persistent=False)

    def _joint_obs(self, obs: th.Tensor, opp_obs: th.Tensor | None) -> th.Tensor:
        batch = obs.shape[0]
        if not self.n_opponents:
            return obs.reshape(batch, -1)
        if opp_obs is None:
            raise ValueError(f"this critic sees {self.n_opponents} opponents: pass their observations and actions")
        return th.cat([obs.reshape(batch, -1), opp_obs.reshape(batch, -1)], dim=-1)

    def _opp_actions(self, opp_actions: th.Tensor | None, batch: int) -> th.Tensor:
        if not self.n_opponents:
            return th.zeros(batch, 0, device=self.agent_ids.device)
        if opp_actions is None:
            raise ValueError(f"this critic sees {self.n_opponents} opponents: pass their observations and actions")
        return opp_actions.reshape(batch, -1)

    def _first_layer(self) -> nn.Linear:
        first = self.q_net[0]
        assert isinstance(first, nn.Linear)
        return first

    def _shared_pre_activation(self, joint_obs: th.Tensor, actions: th.Tensor, opp_actions: th.Tensor) -> th.Tensor:
        """
        The first layer's pre-activation without the agent-id columns, computed once for the N agents.

        The centralized input of agent j is ``[joint, onehot(j)]``, so the first layer gives
        ``W_joint joint + b + W_id[:, j]``: only the last term depends on j. Evaluating ``q_net`` on N copies of the
        joint input (one per agent id) would repeat the largest matrix product N times.

        :return: ``(B, H)``
        """
        first = self._first_layer()
        joint = th.cat([joint_obs, actions.reshape(actions.shape[0], -1), opp_actions], dim=-1)
        return th.addmm(first.bias, joint, first.weight[:, : joint.shape[-1]].T)

    def _q_from_pre_activation(self, pre: th.Tensor) -> th.Tensor:
        """:param pre: ``(B, N, H)`` first-layer pre-activations per agent :return: ``(B, N)`` Q values"""
        batch, n, hidden = pre.shape
        return self.q_net[1:](pre.reshape(batch * n, hidden)).reshape(batch, n)

    def forward(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        opp_obs: th.Tensor | None = None,
        opp_actions: th.Tensor | None = None,
    ) -> th.Tensor:
        """
        :param obs: ``(B, N, obs_dim)`` joint observations of a copy
        :param actions: ``(B, N, action_dim)`` joint actions
        :param opp_obs: ``(B, K, obs_dim)`` the other team's observations (with ``n_opponents``)
        :param opp_actions: ``(B, K, action_dim)`` the other team's actions
        :return: ``(B, N)``: each agent's Q value
        """
        if self.local:
            return self.q_net(th.cat([obs, actions], dim=-1)).squeeze(-1)
        batch = obs.shape[0]
        shared = self._shared_pre_activation(self._joint_obs(obs, opp_obs), actions, self._opp_actions(opp_actions, batch))
        id_columns = self._first_layer().weight[:, -self.n_agents :].T  # (N, H): W_id[:, j] for each agent j
        return self._q_from_pre_activation(shared[:, None, :] + id_columns[None])

    def own_action_q(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        own: th.Tensor,
        opp_obs: th.Tensor | None = None,
        opp_actions: th.Tensor | None = None,
    ) -> th.Tensor:
        """
        Each agent's Q value with its own action replaced (the actor update): others keep their actions.

        Agent j's input differs from the buffer's joint input only in its own action slot, so its first-layer
        pre-activation is the shared one plus ``W_{a_j} (own_j - a_j) + W_id[:, j]``.

        :param obs: ``(B, N, obs_dim)``
        :param actions: ``(B, N, action_dim)`` actions of the buffer
        :param own: ``(B, N, action_dim)`` each agent's new action
        :param opp_obs: ``(B, K, obs_dim)`` the other team's observations (with ``n_opponents``)
        :param opp_actions: ``(B, K, action_dim)`` the other team's actions (kept as in the buffer)
        :return: ``(B, N)``: ``Q_j(o, a_1..own_j..a_N)``
        """
        if self.local:
            return self.forward(obs, own)
        n, action_dim = self.n_agents, actions.shape[-1]
        batch = obs.shape[0]
        joint_obs = self._joint_obs(obs, opp_obs)
        shared = self._shared_pre_activation(joint_obs, actions, self._opp_actions(opp_actions, batch))
        weight = self._first_layer().weight
        start = joint_obs.shape[-1]
        action_columns = weight[:, start : start + n * action_dim].reshape(-1, n, action_dim)  # (H, N, a)
        change = th.einsum("bna,hna->bnh", own - actions, action_columns)
        return self._q_from_pre_activation(shared[:, None, :] + change + weight[:, -n:].T[None])


def _checked_net_arch(net_arch: list[int] | dict[str, list[int]] | None) -> list[int] | dict[str, list[int]]:
    """:return: ``net_arch`` as a list, or a ``{pi, qf}`` dict of lists (SB3's ``get_actor_critic_arch`` only asserts)
    :raises ValueError: for a dict without exactly the keys ``pi`` and ``qf``"""
    if net_arch is None:
        return [64, 64]
    if isinstance(net_arch, dict):
        if set(net_arch) != {"pi", "qf"}:
            raise ValueError(
                f"MADDPG net_arch={net_arch!r}: a mapping needs exactly the keys pi (actor) and qf (critic), "
                "e.g. {pi: [256, 256], qf: [64, 64]}; a list sets both"
            )
        return {key: [int(n) for n in layers] for key, layers in net_arch.items()}
    return [int(n) for n in net_arch]


class MADDPGPolicy(BasePolicy):
    """
    :param observation_space: per-agent observation space
    :param action_space: per-agent action space (Box on the simplex: the actor outputs a softmax)
    :param lr_schedule: learning rate schedule (actor and critic)
    :param net_arch: hidden layers of actor and critic (the paper: 2 x 64), or ``dict(pi=[...], qf=[...])`` for
        different layers (as SB3's TD3)
    :param activation_fn: activation (the paper: ReLU)
    :param n_agents: agents per copy (the centralized critic's width)
    :param local_critic: ``Q(o_j, a_j)`` instead of the centralized critic (the papers' DDPG)
    :param n_opponents: agents of the other team per copy that the centralized critic sees (team training)
    :param deterministic_action: the action of ``predict(deterministic=True)`` and of the exported actor:
        ``softmax`` (``softmax(logits)``, SPEC 0.2) or ``argmax`` (one-hot of the largest logit, the mode of the
        categorical policy that the Gumbel-softmax samples relax); training is the same either way
    :param optimizer_class: optimizer (the paper: Adam)
    :param optimizer_kwargs: its keyword arguments
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_agents: int = 1,
        local_critic: bool = False,
        n_opponents: int = 0,
        deterministic_action: str = "softmax",
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=False,
        )
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"MADDPG acts on the simplex of a flat Box action space, got {action_space}")
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"MADDPG needs flat Box observations, got {observation_space}")
        if deterministic_action not in DETERMINISTIC_ACTIONS:
            raise ValueError(
                f"deterministic_action={deterministic_action!r}: use one of {', '.join(DETERMINISTIC_ACTIONS)} "
                "(policy_kwargs: {deterministic_action: argmax})"
            )
        self.deterministic_action = deterministic_action
        self.net_arch = _checked_net_arch(net_arch)
        actor_arch, critic_arch = get_actor_critic_arch(self.net_arch)
        self.activation_fn = activation_fn
        self.n_agents = n_agents
        self.local_critic = local_critic
        self.n_opponents = 0 if local_critic else n_opponents
        obs_dim = int(observation_space.shape[0])
        action_dim = int(action_space.shape[0])
        self.actor = nn.Sequential(*create_mlp(obs_dim, action_dim, actor_arch, activation_fn))
        self.critic = MADDPGCritic(obs_dim, action_dim, n_agents, critic_arch, activation_fn, local_critic, self.n_opponents)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.actor_target.requires_grad_(False)
        self.critic_target.requires_grad_(False)
        self.actor_optimizer = optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.critic_optimizer = optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_agents=self.n_agents,
            local_critic=self.local_critic,
            n_opponents=self.n_opponents,
            deterministic_action=self.deterministic_action,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        """:return: actions for a batch of single-agent observations"""
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """Deterministic: :attr:`deterministic_action` of the logits; exploring: a Gumbel-softmax sample (openai/maddpg)."""
        logits = self.actor(observation)
        if not deterministic:
            return gumbel_softmax(logits)
        return argmax_action(logits) if self.deterministic_action == "argmax" else th.softmax(logits, dim=-1)

    def onnx_actor(self) -> nn.Module:
        """:return: the deterministic actor as a module (observation -> action), for ONNX export"""
        return DETERMINISTIC_ACTIONS[self.deterministic_action](self.actor)

    def set_training_mode(self, mode: bool) -> None:
        """Put the actor and critic in training or evaluation mode (nothing to do if they are in it: SB3 sets the
        mode at every env step and every update, and a walk through the modules costs more than a small batch's
        forward pass)."""
        if self.training == mode and self.actor.training == mode and self.critic.training == mode:
            return
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode


MlpPolicy = MADDPGPolicy
