"""What acts for a team's model outside its own ``learn``: in the other team's critic target, and once it stopped."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_marl.common.joint_actor import JointActorModel

__all__ = ["opponent_actor", "sampling_actor"]


def opponent_actor(model: BaseAlgorithm) -> Callable[[th.Tensor], th.Tensor]:
    """
    The other team's actions at given observations, for a MADDPG critic target.

    :param model: the other team's model
    :return: ``obs (..., d) -> actions (..., a)``: Gumbel-softmax samples of its target actor (MADDPG, as
        openai/maddpg's target policies of all agents), else its deterministic ``predict``
    """
    if isinstance(model, JointActorModel):
        return model.target_actions

    def act(obs: th.Tensor) -> th.Tensor:
        flat = obs.reshape(-1, obs.shape[-1]).cpu().numpy()
        actions, _ = model.predict(flat, deterministic=True)
        out = th.as_tensor(np.asarray(actions, dtype=np.float32), device=obs.device)
        return out.reshape(*obs.shape[:-1], -1)

    return act


def sampling_actor(model: BaseAlgorithm) -> Callable[[np.ndarray], np.ndarray]:
    """:return: ``obs -> actions`` of a model that has stopped learning (sampling, as in training)"""

    def act(obs: np.ndarray) -> np.ndarray:
        return np.asarray(model.predict(obs, deterministic=False)[0])

    return act
