"""
The team-training schema (``zoo_configs/teams.yml``, :mod:`sb3_marl.teams.schema`): what the shipped blocks load to,
pinned from the loader before the schema became dataclasses.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from sb3_marl.config import load_team_hyperparams
from sb3_marl.registry import ALGOS

ROOT = Path(__file__).resolve().parents[1]
TEAMS_FILE = ROOT / "zoo_configs" / "teams.yml"


def plain(value: Any) -> Any:
    """:return: a value as JSON data, classes and callables by their qualified names, tuples and sets tagged"""
    if isinstance(value, dict):
        return {str(key): plain(item) for key, item in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list):
        return [plain(item) for item in value]
    if isinstance(value, tuple):
        return {"tuple": [plain(item) for item in value]}
    if isinstance(value, frozenset | set):
        return {"set": sorted(plain(item) for item in value)}
    if isinstance(value, type) or callable(value):
        return f"{value.__module__}.{value.__qualname__}"
    return value


def fingerprint(config: Any) -> str:
    """:return: the sha256 prefix of everything a team-training block loads to (the typed values and the saved form)"""
    fields = {
        "n_envs": config.n_envs,
        "n_timesteps": config.n_timesteps,
        "env_kwargs": config.env_kwargs,
        "algos": config.algos,
        "hyperparams": config.hyperparams,
        "saved": config.saved,
        "init_actor_from": config.init_actor_from,
        "scripted": config.scripted,
        "cloned": config.cloned,
        "init_critic": config.init_critic,
        "clone_gradient_steps": config.clone_gradient_steps,
    }
    return hashlib.sha256(json.dumps(plain(fields), sort_keys=True).encode()).hexdigest()[:16]


#: env id -> the fingerprint of its block of zoo_configs/teams.yml (``Unknown-v0`` gets the default block)
SHIPPED = {
    "Unknown-v0": "6c19fba6816e322b",
    "DefenseAttackTeams-2v2-v0": "7b51bed6fd5c3f5c",
    "DefenseAttackTeams-3v2-v0": "876dfdbc4c18f594",
    "DefenseAttackTeams-5v3-v0": "7b15d7735d3f0c56",
    "DefenseAttackTeams-6v4-v0": "876dfdbc4c18f594",
}
#: ``-params`` of the 5v3 block that set every team key -> the fingerprint
OVERRIDES: dict[str, tuple[dict[str, Any], str]] = {
    "every_team_key": (
        {
            "n_envs": 4,
            "env_kwargs": {"attacker_event_bonus": 1.0},
            "attacker.clone_policy": "rule",
            "attacker.clone_steps": 300,
            "attacker.clone_gradient_steps": 50,
            "attacker.scripted_policy": "rule",
            "attacker.scripted_copies": 2,
            "attacker.learning_rate": 0.002,
            "defender.init_actor_from": "defender.zip",
            "defender.init_critic": True,
            "defender.see_opponents": False,
            "defender.critic_warmup": 1000,
        },
        "668b7b970bc8d9b0",
    ),
    "clone_defaults": ({"attacker.clone_policy": "rule", "defender.init_actor_from": "d.zip"}, "f68367c7ded6fff1"),
}


@pytest.mark.parametrize("env_id", sorted(SHIPPED))
def test_shipped_blocks_load_as_before(env_id: str) -> None:
    assert fingerprint(load_team_hyperparams(TEAMS_FILE, env_id, ALGOS)) == SHIPPED[env_id]


@pytest.mark.parametrize("name", sorted(OVERRIDES))
def test_team_keys_load_as_before(name: str) -> None:
    overrides, expected = OVERRIDES[name]
    config = load_team_hyperparams(TEAMS_FILE, "DefenseAttackTeams-5v3-v0", ALGOS, overrides=overrides)
    assert fingerprint(config) == expected
