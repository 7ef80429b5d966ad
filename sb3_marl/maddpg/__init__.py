"""MADDPG and the papers' DDPG (``local_critic=True``)."""

from sb3_marl.maddpg.maddpg import MADDPG
from sb3_marl.maddpg.policies import MADDPGPolicy, MlpPolicy

__all__ = ["MADDPG", "MADDPGPolicy", "MlpPolicy"]
