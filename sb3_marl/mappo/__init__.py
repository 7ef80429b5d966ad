"""MAPPO: PPO with a centralized critic over the joint observation of each env copy."""

from sb3_marl.mappo.mappo import MAPPO, JointObservationWrapper
from sb3_marl.mappo.policies import MAPPOPolicy, MlpPolicy, joint_observations

__all__ = ["MAPPO", "JointObservationWrapper", "MAPPOPolicy", "MlpPolicy", "joint_observations"]
