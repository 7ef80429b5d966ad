"""Stopping a team run right after its first checkpoint, as a kill would (shared by the team checkpoint tests)."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from sb3_marl.teams.team_checkpoints import TeamCheckpointer


class Interrupted(Exception):
    """Raised at the first rollout start after a team checkpoint (the env is left at that step)."""


class InterruptAfterCheckpoint(BaseCallback):
    """
    :param checkpointer: the run's team checkpointer
    """

    def __init__(self, checkpointer: TeamCheckpointer) -> None:
        super().__init__()
        self.checkpointer = checkpointer

    def _on_rollout_start(self) -> None:
        if self.checkpointer.saved:
            raise Interrupted

    def _on_step(self) -> bool:
        return True
