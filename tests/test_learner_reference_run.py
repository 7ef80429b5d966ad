"""
Pinned short runs of every MADDPG and MAPPO training option (Q-filtered cloning, the active-agent mask, the critic
warm-up, the critic with and without the other team, single-team MADDPG and its DDPG): a seeded run gives the same
parameters, bit for bit, as when the digests below were recorded, so a refactor of how these options reach the
learner leaves what it learns unchanged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from stable_baselines3 import PPO
from test_team_reference_run import digest, short_run

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.mappo import MAPPO
from sb3_marl.saving import load
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.vec_env.team_vec_env import team_views

#: name -> (overrides of the tiny team block, sha256 prefix of the attacker's and the defender's parameters)
TEAM_RUNS: dict[str, tuple[dict[str, Any], tuple[str, str]]] = {
    "q_filtered_cloning": (
        {"attacker.bc_policy": "rule", "attacker.bc_weight": 2.0},
        ("907d95d36bcf7775", "14904666eddcf537"),
    ),
    "active_mask": ({"attacker.mask_inactive_agents": True}, ("e98a8ff88406e91b", "25088471dd65532e")),
    "own_team_critic": ({"defender.see_opponents": False}, ("e8b9ed98279a6de0", "aaf4d1ec658915a7")),
    "critic_warmup": (
        {"attacker.critic_warmup": 64, "defender.critic_warmup": 10**12},
        ("1f4e461563c343d3", "ba99ce1a44e43bff"),
    ),
    "every_option": (
        {
            "attacker.bc_policy": "rule",
            "attacker.mask_inactive_agents": True,
            "attacker.critic_warmup": 32,
            "defender.see_opponents": False,
            "defender.mask_inactive_agents": True,
        },
        ("10d50f46d5c7e24a", "d402cea46e7dabd8"),
    ),
}

SINGLE = {"learning_starts": 64, "batch_size": 32, "train_freq": 4, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}
#: name -> (MADDPG keyword arguments, sha256 prefix of the parameters after a seeded single-team run)
SINGLE_RUNS: dict[str, tuple[dict[str, Any], str]] = {
    "maddpg": ({}, "1b2daff57059b5fb"),
    "ddpg": ({"local_critic": True}, "6c609f8c522aa380"),
}

MAPPO_TINY = {"n_steps": 48, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
PPO_TINY = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
#: name -> (MAPPO keyword arguments, sha256 prefix of the MAPPO attacker's and the PPO defender's parameters)
MAPPO_RUNS: dict[str, tuple[dict[str, Any], tuple[str, str]]] = {
    "sees_opponents": ({}, ("e4259e69627ad1ba", "1b64bee377102a7a")),
    "own_team": ({"critic_sees_opponents": False}, ("3aab533ba730363c", "70106335c45c98a5")),
}


@pytest.mark.parametrize("name", sorted(TEAM_RUNS))
def test_seeded_team_option_run_is_pinned(name: str) -> None:
    overrides, (attacker, defender) = TEAM_RUNS[name]
    assert short_run(overrides) == {"attacker": attacker, "defender": defender}


@pytest.mark.parametrize("name", sorted(SINGLE_RUNS))
def test_seeded_single_team_run_is_pinned(name: str) -> None:
    kwargs, expected = SINGLE_RUNS[name]
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=3)
    model = MADDPG("MlpPolicy", env, seed=3, **{**SINGLE, **kwargs})
    model.learn(768)
    assert digest(model.policy) == expected


@pytest.mark.parametrize("name", sorted(MAPPO_RUNS))
def test_seeded_mappo_team_run_is_pinned(name: str) -> None:
    kwargs, (attacker, defender) = MAPPO_RUNS[name]
    specs = {
        "attacker": TeamModelSpec(MAPPO, {**MAPPO_TINY, **kwargs}, "mappo"),
        "defender": TeamModelSpec(PPO, PPO_TINY, "ppo"),
    }
    trainer = TeamTrainer(make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=5), specs, seed=5)
    try:
        trainer.learn(96 * trainer.env.num_envs)
        got = {team: digest(model.policy) for team, model in trainer.models.items()}
    finally:
        trainer.close()
    assert got == {"attacker": attacker, "defender": defender}


#: zips of a tiny team run saved before the options left MADDPG's constructor (attacker: ``bc_policy: rule``,
#: ``bc_weight: 2``, ``mask_inactive_agents``, ``critic_warmup: 100``; defender: ``see_opponents: false``,
#: ``critic_warmup: 10**12``), and the digests after 48 more env steps of both, loaded
LEGACY = Path(__file__).parent / "data" / "legacy_maddpg"
#: the env kwargs of the run (zoo_configs/teams.yml, DefenseAttackTeams-2v2-v0)
TEAM_ENV_KWARGS = {"event_bonus": 2.0, "time_in_obs": True, "attacker_order": "threat", "status_in_obs": True}
LEGACY_CONTINUED = {"attacker": "1273026585cfd4fc", "defender": "219a545300319110"}


def test_zips_saved_with_the_former_options_train_on_as_before() -> None:
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=7, env_kwargs=TEAM_ENV_KWARGS)
    views = team_views(env, env.layout.team_names)
    models = {
        team: load(LEGACY / f"DefenseAttackTeams-2v2-v0_{team}.zip", env=views[team], device="cpu")
        for team in ("attacker", "defender")
    }
    trainer = TeamTrainer.from_models(env, models, views=views, seed=7)
    try:
        trainer.learn(48 * env.num_envs)
        got = {team: digest(model.policy) for team, model in trainer.models.items()}
    finally:
        trainer.close()
    assert got == LEGACY_CONTINUED
