"""
Extra parts of the MADDPG actor loss, each a small :class:`ActorTerm`: a term may reweight the per-agent mean of
``-Q + actor_logits_reg * mean(logits^2)`` (:class:`ActiveAgentMask`) or add a loss of its own
(:class:`QFilteredCloning`). A model without terms is the plain MADDPG of the papers.

A zip records its terms as plain data (:meth:`ActorTerm.config`, rebuilt by :func:`terms_from_configs`), so a
loaded model trains on with the same loss.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import torch as th

from sb3_marl.common.joint_replay_buffer import JointSamples
from sb3_marl.maddpg.q_filter import q_filtered_bc_loss

if TYPE_CHECKING:
    from sb3_marl.maddpg.policies import MADDPGPolicy

__all__ = ["ActiveAgentMask", "ActorTerm", "QFilteredCloning", "terms_from_configs"]


class ActorTerm:
    """
    A part of the actor loss beyond ``-Q + actor_logits_reg * mean(logits^2)``: :meth:`weights` of the per-agent
    mean, or an extra :meth:`loss`; the defaults leave the loss as it is.
    """

    #: the term's name in a zip's ``actor_term_configs``
    kind: ClassVar[str] = ""
    #: whether the hand-written gradient step (:class:`~sb3_marl.maddpg.fused_step.FusedStep`) computes the actor
    #: gradients with this term (else the autograd step runs)
    fused: ClassVar[bool] = False
    #: keyword arguments of the replay buffer that the term needs
    buffer_kwargs: ClassVar[Mapping[str, Any]] = {}

    def weights(self, data: JointSamples) -> th.Tensor | None:
        """:return: ``(B, N)`` weights that sum to 1, replacing the mean over the (copy-step, agent) pairs, or None"""
        return None

    def loss(
        self, policy: MADDPGPolicy, data: JointSamples, logits: th.Tensor, weights: th.Tensor | None
    ) -> tuple[th.Tensor, dict[str, float]] | None:
        """
        :param policy: the model's policy (its critic rates actions)
        :param data: the joint samples of the step
        :param logits: ``(B, N, a)`` the actor's logits at ``data.observations``
        :param weights: the per-agent weights of the step (None: the mean)
        :return: the term to add to the actor loss and the figures to log (``train/<name>``), or None
        """
        return None

    def config(self) -> dict[str, Any]:
        """:return: the term as plain data (``kind`` and the constructor's keyword arguments)"""
        return {"kind": self.kind}


class ActiveAgentMask(ActorTerm):
    """
    Leave the agents that the env reports inactive (``agent_active`` infos, e.g. captured attackers, whose actions no
    longer move anything) out of the actor loss: its mean runs over the active (copy-step, agent) pairs only; their
    critic values still learn. Without it, such samples (most attacker samples late in an episode) train the actor on
    gradients of actions that have no effect.
    """

    kind = "active_agents"
    fused = True
    buffer_kwargs: ClassVar[Mapping[str, Any]] = {"track_active": True}

    def weights(self, data: JointSamples) -> th.Tensor | None:
        if data.active is None:
            return None
        return data.active / data.active.sum().clamp(min=1.0)


class QFilteredCloning(ActorTerm):
    """
    ``weight`` times the Q-filtered cloning loss towards a scripted policy's actions (Nair et al. 2018, eq. 5;
    :mod:`sb3_marl.maddpg.q_filter`). The scripted policy labels every replayed observation through
    :attr:`labeller`, which the team trainer supplies (``sb3_marl.teams``).

    :param policy: name of a scripted policy of the env (e.g. ``rule``)
    :param weight: weight of the term (> 0)
    """

    kind = "q_filtered_cloning"

    def __init__(self, policy: str, weight: float = 1.0) -> None:
        if not isinstance(policy, str) or not policy:
            raise ValueError(f"bc_policy must name a scripted policy of the env (e.g. 'rule'), got {policy!r}")
        if not float(weight) > 0:
            raise ValueError(f"bc_weight must be > 0, got {weight}; leave bc_policy unset for no cloning term")
        self.policy = policy
        self.weight = float(weight)
        #: ``observations (B, N, obs_dim) -> actions (B, N, a)`` of :attr:`policy` (set by the team trainer)
        self.labeller: Callable[[th.Tensor], th.Tensor] | None = None

    def loss(
        self, policy: MADDPGPolicy, data: JointSamples, logits: th.Tensor, weights: th.Tensor | None
    ) -> tuple[th.Tensor, dict[str, float]] | None:
        if self.labeller is None:
            raise RuntimeError(
                f"bc_policy={self.policy!r} needs the env's scripted actions for the replayed observations, which "
                "the team trainer supplies (train.py --algo teams, sb3_marl.teams): remove bc_policy from this "
                "model's hyperparameters, or set its QFilteredCloning term's labeller yourself"
            )
        opp_obs, opp_actions = data.opponent_observations, data.opponent_actions
        with th.no_grad():
            reference = self.labeller(data.observations).to(logits.dtype)
            critic = policy.critic
            q_reference = critic.own_action_q(data.observations, data.actions, reference, opp_obs, opp_actions)
            q_policy = critic.own_action_q(data.observations, data.actions, th.softmax(logits, -1), opp_obs, opp_actions)
        bc_loss, share = q_filtered_bc_loss(logits, reference, q_reference, q_policy, weights)
        return self.weight * bc_loss, {"bc_loss": bc_loss.item(), "bc_filter_share": share.item()}

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "policy": self.policy, "weight": self.weight}


_KINDS: dict[str, type[ActorTerm]] = {cls.kind: cls for cls in (ActiveAgentMask, QFilteredCloning)}


def terms_from_configs(configs: Iterable[Mapping[str, Any]]) -> list[ActorTerm]:
    """
    :param configs: :meth:`ActorTerm.config` of each term
    :return: the terms
    :raises TypeError: for an unknown kind or bad arguments (e.g. of an edited zip)
    """
    terms = []
    for config in configs:
        if not isinstance(config, Mapping) or config.get("kind") not in _KINDS:
            raise TypeError(f"not a MADDPG actor term ({', '.join(sorted(_KINDS))}): {config!r}")
        kwargs = {key: value for key, value in config.items() if key != "kind"}
        try:
            terms.append(_KINDS[str(config["kind"])](**kwargs))
        except ValueError as err:
            raise TypeError(f"MADDPG actor term {config!r}: {err}") from err
    return terms
