"""
The former home of the team-training schema, now :mod:`sb3_marl.teams.schema` (a dataclass per part of a team's
block): its names, for code that imports them from here or from :mod:`sb3_marl.config`.
"""

from __future__ import annotations

from sb3_marl.teams.knobs import knob_names
from sb3_marl.teams.schema import (
    DEFAULT_CLONE_STEPS,
    TEAMS_TOP_KEYS,
    Clone,
    Scripted,
    WarmStart,
    load_team_hyperparams,
    validate_teams_file,
)
from sb3_marl.teams.schema import TeamsRun as TeamsConfig

__all__ = [
    "CLONE_GRADIENT_STEPS_KEY",
    "CLONE_POLICY_KEY",
    "CLONE_STEPS_KEY",
    "DEFAULT_CLONE_STEPS",
    "INIT_ACTOR_KEY",
    "INIT_CRITIC_KEY",
    "SCRIPTED_COPIES_KEY",
    "SCRIPTED_POLICY_KEY",
    "TEAMS_TOP_KEYS",
    "TeamsConfig",
    "load_team_hyperparams",
    "validate_teams_file",
]

INIT_ACTOR_KEY, INIT_CRITIC_KEY = knob_names(WarmStart)
CLONE_POLICY_KEY, CLONE_STEPS_KEY, CLONE_GRADIENT_STEPS_KEY = knob_names(Clone)
SCRIPTED_POLICY_KEY, SCRIPTED_COPIES_KEY = knob_names(Scripted)
