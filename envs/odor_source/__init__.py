"""Seed 001's odor-source-localization room."""

from envs.odor_source.odor_source import OdorSourceEnv, env, parallel_env, raw_env
from envs.odor_source.plume import PuffPlume
from envs.odor_source.plume_config import TURBULENCE, PlumeConfig
from envs.odor_source.scenario import CONDITIONS, OdorSourceConfig, OdorSourceCore, summarize
from envs.odor_source.wind import MeanWindField

__all__ = [
    "CONDITIONS",
    "TURBULENCE",
    "MeanWindField",
    "OdorSourceConfig",
    "OdorSourceCore",
    "OdorSourceEnv",
    "PlumeConfig",
    "PuffPlume",
    "env",
    "parallel_env",
    "raw_env",
    "summarize",
]
