"""What the team trainer, the evaluators and the studies need of a model with one actor over the simplex."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import torch as th

__all__ = ["JointActorModel"]


@runtime_checkable
class JointActorModel(Protocol):
    """
    A model whose agents share one actor of logits over the action simplex and whose critic learns from joint
    samples (:class:`~sb3_marl.maddpg.MADDPG` and its DDPG): the other team's critics can draw its target actions,
    its replay buffer stores the actions the env executed (so a scripted policy may play its slots), and its
    deterministic action (``softmax`` / ``argmax``) can be chosen at evaluation.
    """

    #: agents per env copy
    n_agents: int
    #: agents of the other team per copy that its critic sees (0: none)
    n_opponents: int
    #: the other team's actions at given observations, for its critic target (set by the team trainer)
    opponent_policy: Callable[[th.Tensor], th.Tensor] | None
    #: the deterministic action of its policy: ``softmax`` or ``argmax`` of the logits
    deterministic_action: str

    def target_actions(self, observations: th.Tensor) -> th.Tensor:
        """:return: ``(..., a)`` Gumbel-softmax samples of its target actor at ``(..., d)`` observations"""
        ...
