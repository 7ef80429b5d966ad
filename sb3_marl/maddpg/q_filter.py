"""
Q-filtered behaviour-cloning term of the MADDPG actor loss (``bc_policy``, ``bc_weight``).

Nair et al. 2018, "Overcoming Exploration in Reinforcement Learning with Demonstrations", eq. (5): the actor is pulled
towards a reference action only where the critic rates that action above the actor's own,
``L_BC = sum_i CE(a_ref_i, pi(o_i)) * 1[Q(o_i, a_ref_i) > Q(o_i, pi(o_i))]``. There the reference policy is a
scripted one of the env (e.g. the defense game's ``rule`` attackers) that labels every replayed observation, so the
actor keeps what the script does well and reinforcement learning changes it only where its critic finds better. The
paper's squared distance is replaced by the cross-entropy on ``softmax(logits)`` that the behaviour-cloning start
fits (:mod:`sb3_marl.teams.behaviour_cloning`): the actions are points of the 5-way simplex.
"""

from __future__ import annotations

import torch as th
from torch.nn import functional as F


def q_filtered_bc_loss(
    logits: th.Tensor,
    reference: th.Tensor,
    q_reference: th.Tensor,
    q_policy: th.Tensor,
    weight: th.Tensor | None = None,
) -> tuple[th.Tensor, th.Tensor]:
    """
    :param logits: ``(B, N, a)`` the actor's logits
    :param reference: ``(B, N, a)`` the reference actions (points of the simplex)
    :param q_reference: ``(B, N)`` each agent's critic value with its own action replaced by the reference one
    :param q_policy: ``(B, N)`` the same with the actor's deterministic action
    :param weight: ``(B, N)`` weights that sum to 1 (e.g. the active agents only); ``None``: the mean
    :return: ``(loss, share)``: the filtered cross-entropy (gradient only through ``logits``) and the share of the
        samples where the reference action is rated higher
    """
    keep = (q_reference > q_policy).to(logits.dtype).detach()
    cross_entropy = -(reference.detach() * F.log_softmax(logits, dim=-1)).sum(-1)
    if weight is None:
        weight = th.full_like(keep, 1.0 / keep.numel())
    return (cross_entropy * keep * weight).sum(), (keep * weight).sum().detach()
