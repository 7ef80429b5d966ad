"""
The package's action convention: seed 002's eq. (4) order ``[left, right, up, down, stop]``.

A 5-vector ``a`` gives the force ``u = ((right - left), (up - down)) * alpha`` (eq. 5); ``stop`` adds no force, so
braking comes from the damping. Converters to and from openai MPE (``[noop, +x, -x, +y, -y]``) and MPE2's
continuous order (``[no_action, left, right, down, up]``) keep policies portable.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

ACTION_NAMES = ("left", "right", "up", "down", "stop")
LEFT, RIGHT, UP, DOWN, STOP = range(5)
# Index maps: position k of the other convention holds our index ORDER[k].
_OPENAI_ORDER = np.array([STOP, RIGHT, LEFT, UP, DOWN])
_MPE2_ORDER = np.array([STOP, LEFT, RIGHT, DOWN, UP])


def agent_action_space(action_type: str) -> spaces.Space:
    """
    :param action_type: ``simplex`` (Box(0, 1, (5,)) in the order above) or ``discrete`` (Discrete(5): one index)
    :return: the action space of one agent
    """
    if action_type == "discrete":
        return spaces.Discrete(5)
    return spaces.Box(0.0, 1.0, (5,), np.float32)


def simplex_to_force(actions: np.ndarray, alpha: float) -> np.ndarray:
    """
    Eq. (5): ``u_x = (right - left) * alpha``, ``u_y = (up - down) * alpha``.

    :param actions: array ``(..., 5)`` in the order ``[left, right, up, down, stop]``
    :param alpha: sensitivity coefficient
    :return: forces ``(..., 2)``
    """
    fx = actions[..., RIGHT] - actions[..., LEFT]
    fy = actions[..., UP] - actions[..., DOWN]
    return np.stack([fx, fy], axis=-1) * alpha


def discrete_to_simplex(indices: np.ndarray) -> np.ndarray:
    """:return: one-hot 5-vectors ``(..., 5)`` of ``Discrete(5)`` actions (same order)"""
    return np.eye(5, dtype=np.float32)[np.asarray(indices, dtype=np.int64)]


def from_openai_mpe(actions: np.ndarray) -> np.ndarray:
    """:param actions: ``(..., 5)`` in openai MPE order ``[noop, +x, -x, +y, -y]``; :return: ours"""
    out = np.empty_like(actions)
    out[..., _OPENAI_ORDER] = actions
    return out


def to_openai_mpe(actions: np.ndarray) -> np.ndarray:
    """:param actions: ``(..., 5)`` in our order; :return: openai MPE order"""
    return actions[..., _OPENAI_ORDER]


def from_mpe2_continuous(actions: np.ndarray) -> np.ndarray:
    """:param actions: ``(..., 5)`` in MPE2 order ``[no_action, left, right, down, up]``; :return: ours"""
    out = np.empty_like(actions)
    out[..., _MPE2_ORDER] = actions
    return out


def to_mpe2_continuous(actions: np.ndarray) -> np.ndarray:
    """:param actions: ``(..., 5)`` in our order; :return: MPE2 continuous order"""
    return actions[..., _MPE2_ORDER]
