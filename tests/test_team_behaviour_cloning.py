"""Behaviour-cloning start of a team's actor from a scripted policy of the env (``clone_policy`` / ``clone_steps``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import rule_attacker
from sb3_marl import make_vec_env
from sb3_marl.config import ConfigError, load_team_hyperparams
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.behaviour_cloning import CloneError

ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 16,
    "batch_size": 16,
    "train_freq": 4,
    "buffer_size": 4000,
    "policy_kwargs": {"net_arch": [32, 32], "deterministic_action": "softmax"},
}


def trainer(clone: tuple[str, int] | None, seed: int = 5, monitor_dir: str | None = None) -> TeamTrainer:
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg", clone=clone),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=4, seed=seed, monitor_dir=monitor_dir), specs, seed=seed)


def rule_gap(model: MADDPG, seed: int) -> float:
    """:return: mean L1 distance between the model's deterministic attacker actions and the rule's, on observations
    of an env the fit never saw (other seed, random play)"""
    env = make_vec_env(ENV_ID, n_envs=4, seed=seed)
    slots = env.layout.team_slots("attacker")
    obs, gaps = env.reset(), []
    rng = np.random.default_rng(seed)
    for _ in range(30):
        actions, _ = model.predict(obs[slots], deterministic=True)
        rule = np.stack([rule_attacker(row) for row in obs[slots]])
        gaps.append(np.abs(actions - rule).sum(axis=1))
        obs, _, _, _ = env.step(rng.dirichlet(np.ones(5), size=len(obs)).astype(np.float32))
    env.close()
    return float(np.concatenate(gaps).mean())


def test_cloned_attackers_act_like_the_rule_before_any_learning() -> None:
    """The fitted actor plays the rule attackers' simplex actions on unseen observations, the actor target holds the
    same weights, and an uncloned actor is far from the rule."""
    cloned = trainer(("rule", 300))
    plain = trainer(None)
    attacker = cloned.models["attacker"]
    assert isinstance(attacker, MADDPG)
    fit = cloned.clones["attacker"]
    assert fit["policy"] == "rule" and fit["steps"] == 300 and fit["samples"] == 300 * 4 * 2
    assert fit["loss_after"] < fit["loss_before"] and fit["l1_after"] < 0.15
    assert rule_gap(attacker, seed=99) < 0.15
    plain_attacker = plain.models["attacker"]
    assert isinstance(plain_attacker, MADDPG) and rule_gap(plain_attacker, seed=99) > 0.6
    for name, value in attacker.policy.actor.state_dict().items():
        assert th.equal(value, attacker.policy.actor_target.state_dict()[name])
    assert cloned.clones.keys() == {"attacker"} and plain.clones == {}


def test_cloning_leaves_the_run_monitor_and_the_other_team_untouched(tmp_path: Path) -> None:
    """The data come from a copy of the env: the run's monitor file has no episode before learning, and the defenders'
    weights equal those of a run without cloning (same seed)."""
    cloned = trainer(("rule", 100), seed=2, monitor_dir=str(tmp_path))
    plain = trainer(None, seed=2)
    cloned.close()
    for file in tmp_path.glob("*.monitor.csv"):
        assert len(file.read_text().strip().splitlines()) <= 2  # the JSON header and the column names only
    for name, value in plain.models["defender"].policy.state_dict().items():
        assert th.equal(value, cloned.models["defender"].policy.state_dict()[name]), name


def test_cloning_errors(tmp_path: Path) -> None:
    """An unknown policy, a team model without logits, and config keys that conflict or are incomplete."""
    with pytest.raises(CloneError, match=r"clone_policy: unknown policy 'rules'.*rule"):
        trainer(("rules", 10))
    ppo = {
        "attacker": TeamModelSpec(PPO, {"n_steps": 8, "batch_size": 8}, "ppo", clone=("rule", 10)),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    with pytest.raises(CloneError, match=r"needs a MADDPG/DDPG model.*remove clone_policy"):
        TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=0), ppo, seed=0)

    teams = ["attacker", "defender"]
    path = tmp_path / "teams.yml"
    head = "default:\n  n_envs: 4\n  n_timesteps: 10\n  teams:\n    defender: {algo: maddpg}\n"
    path.write_text(head + "    attacker: {algo: maddpg, clone_steps: 100}\n")
    with pytest.raises(ConfigError, match=r"clone_steps needs clone_policy"):
        load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    path.write_text(head + "    attacker: {algo: maddpg, clone_policy: rule, init_actor_from: a.zip}\n")
    with pytest.raises(ConfigError, match=r"clone_policy and init_actor_from both set"):
        load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    path.write_text(head + "    attacker: {algo: maddpg, clone_policy: rule, clone_steps: 0}\n")
    with pytest.raises(ConfigError, match=r"clone_steps"):
        load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    path.write_text(head + "    attacker: {algo: maddpg, clone_policy: rule}\n")
    config = load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    assert config.cloned == {"attacker": ("rule", 1000)} and "clone_policy" not in config.hyperparams["attacker"]
    assert config.saved["teams"]["attacker"]["clone_steps"] == 1000


def test_table3_cloned_rows_are_valid_team_configs() -> None:
    """``maddpg_tuned_bc`` clones the attackers from the rule and plays their softmax; ``maddpg_tuned_bc_br`` also
    freezes the Table 2 defenders."""
    from sb3_marl.experiments.table3 import FROZEN_ACTOR_STEPS, TEAM_ROWS, table2_method

    root = Path(__file__).resolve().parents[1]
    for name in ("maddpg_tuned_bc", "maddpg_tuned_bc_br", "maddpg_tuned_qf_br", "maddpg_tuned_qf", "maddpg_tuned_qf_fw"):
        config = load_team_hyperparams(
            root / "zoo_configs" / "teams.yml",
            "DefenseAttackTeams-5v3-v0",
            ALGOS,
            team_names=["attacker", "defender"],
            overrides={**TEAM_ROWS[name].hyperparams, "defender.init_actor_from": "table2.zip"},  # as the grid adds
        )
        assert config.cloned == {"attacker": ("rule", 1000)} and table2_method(name) == "maddpg_tuned"
        attacker, defender = config.hyperparams["attacker"], config.hyperparams["defender"]
        assert attacker["critic_warmup"] == 100_000
        assert defender["critic_warmup"] == (
            0 if name.endswith("_fw") else FROZEN_ACTOR_STEPS if name.endswith("_br") else 100_000
        )
        assert attacker["policy_kwargs"]["deterministic_action"] == "softmax"
        assert (config.init_critic == {"defender"}) is name.endswith("_fw")
        assert defender.get("see_opponents", True) is not name.endswith("_fw")
        assert attacker["policy_kwargs"]["activation_fn"] is th.nn.ReLU
        assert defender["policy_kwargs"]["deterministic_action"] == "argmax"
        frozen = name.endswith("_br")
        assert (defender["critic_warmup"] == FROZEN_ACTOR_STEPS) is frozen
        assert ("bc_policy" in attacker) is ("_qf" in name) and "bc_policy" not in defender
        if "_qf" in name:
            assert attacker["bc_policy"] == "rule" and attacker["bc_weight"] == 1.0
