"""Versioned shim: ``from envs import defense_attack_v0``."""

from envs.defense_attack.defense_attack import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
