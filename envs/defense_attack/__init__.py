"""Seed 002's defense-and-attack game."""

from envs.defense_attack.config import DefenseAttackConfig
from envs.defense_attack.defense_attack import DefenseAttackEnv, env, parallel_env, raw_env
from envs.defense_attack.scenario import DefenseAttackCore

__all__ = ["DefenseAttackConfig", "DefenseAttackCore", "DefenseAttackEnv", "env", "parallel_env", "raw_env"]
