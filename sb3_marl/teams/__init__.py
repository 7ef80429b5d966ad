"""Two teams learning at once in one env (seed 002, Table 3): a model per team, each on its own team's slots."""

from sb3_marl.teams.team_training import TeamModelSpec, TeamTrainer, opponent_actor

__all__ = ["TeamModelSpec", "TeamTrainer", "opponent_actor"]
