"""Versioned shim: ``from envs import odor_source_v0``."""

from envs.odor_source.odor_source import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
