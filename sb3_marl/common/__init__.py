"""Machinery several multi-agent algorithms share."""

from sb3_marl.common.joint_replay_buffer import JointReplayBuffer, JointSamples

__all__ = ["JointReplayBuffer", "JointSamples"]
