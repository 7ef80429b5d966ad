"""Errors raised while turning a PettingZoo env into an SB3 VecEnv."""

from __future__ import annotations


class IncompatibleAgentSpaces(ValueError):
    """The agents of an env do not share one observation or action space (parameter sharing needs one)."""


class AgentDeathError(RuntimeError):
    """An agent left the game before the episode ended and the VecEnv was not asked to mask it."""


class ClosedVecEnvError(RuntimeError):
    """The VecEnv was used after ``close()``."""
