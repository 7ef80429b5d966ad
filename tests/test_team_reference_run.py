"""
Pinned short team runs: a seeded run built from ``zoo_configs/teams.yml`` (loader, team specs, trainer) gives the
same parameters, bit for bit, as when the digests below were recorded. A refactor of the team schema or the trainer
that changes them changes what a team run learns.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pytest
import torch as th

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.cli.train_teams import team_specs
from sb3_marl.config import load_team_hyperparams
from sb3_marl.registry import ALGOS
from sb3_marl.teams import TeamTrainer

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY = {
    **{f"{team}.learning_starts": 32 for team in ("attacker", "defender")},
    **{f"{team}.train_freq": 4 for team in ("attacker", "defender")},
    **{f"{team}.batch_size": 16 for team in ("attacker", "defender")},
    **{f"{team}.buffer_size": 2000 for team in ("attacker", "defender")},
    **{f"{team}.policy_kwargs": {"net_arch": [16], "deterministic_action": "argmax"} for team in ("attacker", "defender")},
    "n_envs": 2,
}
#: name -> (overrides of the shipped block, sha256 prefix of the attacker's and the defender's parameters)
RUNS: dict[str, tuple[dict[str, Any], tuple[str, str]]] = {
    "plain": ({}, ("e2065693969c55c6", "b27e2f3f23ea55e9")),
    "cloned_and_mixed": (
        {
            "attacker.clone_policy": "rule",
            "attacker.clone_steps": 40,
            "attacker.clone_gradient_steps": 20,
            "attacker.scripted_policy": "rule",
            "attacker.scripted_copies": 1,
            "defender.critic_warmup": 64,
        },
        ("543ba40948dada7c", "ec5233773351d5f1"),
    ),
}


def digest(module: th.nn.Module) -> str:
    """:return: the first 16 hex digits of the sha256 of a module's state dict (sorted names, raw bytes)"""
    out = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        out.update(name.encode())
        out.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return out.hexdigest()[:16]


def short_run(overrides: dict[str, Any], seed: int = 4) -> dict[str, str]:
    """:return: team -> the digest of its policy after 96 env steps of a seeded run of the tiny block"""
    config = load_team_hyperparams(
        ROOT / "zoo_configs" / "teams.yml",
        ENV_ID,
        ALGOS,
        team_names=["attacker", "defender"],
        overrides={**TINY, **overrides},
    )
    env = make_vec_env(ENV_ID, n_envs=config.n_envs, seed=seed, env_kwargs=config.env_kwargs)
    trainer = TeamTrainer(env, team_specs(config), seed=seed)
    try:
        trainer.learn(96 * env.num_envs)
        return {team: digest(model.policy) for team, model in trainer.models.items()}
    finally:
        trainer.close()


@pytest.mark.parametrize("name", sorted(RUNS))
def test_seeded_team_run_is_pinned(name: str) -> None:
    overrides, (attacker, defender) = RUNS[name]
    assert short_run(overrides) == {"attacker": attacker, "defender": defender}
