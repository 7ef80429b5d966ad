"""Versioned shim: ``from envs import warehouse_v0``."""

from envs.warehouse.warehouse import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
