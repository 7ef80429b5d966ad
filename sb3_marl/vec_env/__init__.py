"""Multi-agent PettingZoo envs as SB3 VecEnvs (one slot per agent of each copy)."""

from sb3_marl.vec_env.agent_slots_wrapper import AgentSlotsWrapper
from sb3_marl.vec_env.base import MultiAgentVecEnv
from sb3_marl.vec_env.check_nan import NonFiniteValueError, VecCheckNanAgents
from sb3_marl.vec_env.env_factory import EnvFactory, UnknownEnvError, env_factory, registered_env_ids
from sb3_marl.vec_env.errors import AgentDeathError, ClosedVecEnvError, IncompatibleAgentSpaces
from sb3_marl.vec_env.layout import AgentLayout, EnvLayout
from sb3_marl.vec_env.make_vec_env import make_vec_env
from sb3_marl.vec_env.native_vec_env import NativeVecEnv
from sb3_marl.vec_env.supersuit_vec_env import SuperSuitVecEnv

__all__ = [
    "AgentDeathError",
    "AgentLayout",
    "AgentSlotsWrapper",
    "ClosedVecEnvError",
    "EnvFactory",
    "EnvLayout",
    "IncompatibleAgentSpaces",
    "MultiAgentVecEnv",
    "NativeVecEnv",
    "NonFiniteValueError",
    "SuperSuitVecEnv",
    "UnknownEnvError",
    "VecCheckNanAgents",
    "env_factory",
    "make_vec_env",
    "registered_env_ids",
]
