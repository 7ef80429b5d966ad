"""Opponent mixing in team training: a scripted policy plays one team in some env copies (``scripted_copies``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from stable_baselines3 import PPO

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import rule_attacker
from sb3_marl import make_vec_env
from sb3_marl.config import ConfigError, load_team_hyperparams
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.vec_env.team_vec_env import EXECUTED_ACTION_KEY

ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 16,
    "batch_size": 16,
    "train_freq": 4,
    "buffer_size": 4000,
    "policy_kwargs": {"net_arch": [16]},
}
N_ENVS, SCRIPTED = 4, 1  # copy 0 of 4 has rule attackers


def mixed_trainer(n_envs: int = N_ENVS, copies: int = SCRIPTED) -> TeamTrainer:
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg", scripted=("rule", copies)),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=n_envs, seed=3), specs, seed=3)


def test_scripted_copies_execute_rule_actions_and_the_buffers_store_them() -> None:
    """In copy 0 the env executes the rule attackers' actions (what the defenders see as opponent actions, and what
    the attackers' buffer holds); in the other copies the attackers' own sampled actions."""
    trainer = mixed_trainer()
    assert trainer.scripted == {"attacker": ("rule", SCRIPTED)}
    stepper, attacker = trainer.stepper, trainer.models["attacker"]
    assert isinstance(attacker, MADDPG)
    n_att = trainer.views["attacker"].layout.n_agents  # attackers per copy
    executed: list[np.ndarray] = []
    expected: list[np.ndarray] = []
    step = stepper.env.step

    def logged_step(joint: np.ndarray) -> Any:
        obs = stepper._obs
        assert obs is not None
        rule_slots = stepper.scripted["attacker"][0]
        expected.append(np.stack([rule_attacker(row) for row in obs[rule_slots]]))
        executed.append(joint[rule_slots].copy())
        return step(joint)

    stepper.env.step = logged_step  # type: ignore[method-assign,assignment]
    trainer.learn(N_ENVS * 4 * 60)
    assert len(executed) == 60
    np.testing.assert_allclose(np.concatenate(executed), np.concatenate(expected), atol=1e-6)

    buffer: Any = attacker.replay_buffer
    filled = buffer.pos if not buffer.full else buffer.buffer_size
    actions = buffer.actions[:filled].reshape(filled, N_ENVS, n_att, -1)
    rule_obs = buffer.observations[:filled].reshape(filled, N_ENVS, n_att, -1)[:, :SCRIPTED]
    stored_rule = actions[:, :SCRIPTED].reshape(-1, actions.shape[-1])
    want = np.stack([rule_attacker(row) for row in rule_obs.reshape(-1, rule_obs.shape[-1])])
    np.testing.assert_allclose(stored_rule, want, atol=1e-6)  # executed rule actions in copy 0
    own = actions[:, SCRIPTED:].reshape(-1, actions.shape[-1])
    own_obs = buffer.observations[:filled].reshape(filled, N_ENVS, n_att, -1)[:, SCRIPTED:]
    rule_like = np.stack([rule_attacker(row) for row in own_obs.reshape(-1, own_obs.shape[-1])])
    assert np.abs(own - rule_like).max() > 0.1  # the other copies hold the model's own actions

    defender_model = trainer.models["defender"]
    assert isinstance(defender_model, MADDPG)
    defender: Any = defender_model.replay_buffer
    opp = defender.opponent_actions[:filled].reshape(filled, N_ENVS, n_att, -1)[:, :SCRIPTED]
    np.testing.assert_allclose(opp.reshape(-1, opp.shape[-1]), want, atol=1e-6)
    trainer.close()


def test_only_the_scripted_slots_report_executed_actions() -> None:
    trainer = mixed_trainer()
    view = trainer.views["attacker"]
    view.reset()
    stepper = trainer.stepper
    defender_view = trainer.views["defender"]
    stepper._actions["defender"] = np.stack([defender_view.action_space.sample() for _ in range(defender_view.num_envs)])
    _, _, _, infos = view.step(np.stack([view.action_space.sample() for _ in range(view.num_envs)]))
    per_copy = view.layout.n_agents
    flagged = [i for i, info in enumerate(infos) if EXECUTED_ACTION_KEY in info]
    assert flagged == list(range(SCRIPTED * per_copy))
    trainer.close()


def test_scripted_copies_errors(tmp_path: Path) -> None:
    """A bad count, a missing or unknown policy name, and a team model that cannot store executed actions."""
    with pytest.raises(ValueError, match=r"some, not all, of the 2 env copies"):
        mixed_trainer(n_envs=2, copies=2)
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg", scripted=("rules", 1)),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    with pytest.raises(ValueError, match=r"unknown policy 'rules'.*rule"):
        TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=0), specs, seed=0)
    ppo = {
        "attacker": TeamModelSpec(PPO, {"n_steps": 8, "batch_size": 8}, "ppo", scripted=("rule", 1)),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    with pytest.raises(ValueError, match=r"need a MADDPG/DDPG model.*remove scripted_copies"):
        TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=0), ppo, seed=0)

    teams = ["attacker", "defender"]
    path = tmp_path / "teams.yml"
    head = "default:\n  n_envs: 4\n  n_timesteps: 10\n  teams:\n    defender: {algo: maddpg}\n"
    path.write_text(head + "    attacker: {algo: maddpg, scripted_copies: 1}\n")
    with pytest.raises(ConfigError, match=r"scripted_copies needs scripted_policy"):
        load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    path.write_text(head + "    attacker: {algo: maddpg, scripted_copies: 4, scripted_policy: rule}\n")
    with pytest.raises(ConfigError, match=r"scripted_copies=4 must be below n_envs=4"):
        load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    path.write_text(head + "    attacker: {algo: maddpg, scripted_copies: 1, scripted_policy: rule}\n")
    config = load_team_hyperparams(path, ENV_ID, ALGOS, team_names=teams)
    assert config.scripted == {"attacker": ("rule", 1)} and "scripted_copies" not in config.hyperparams["attacker"]
    assert config.saved["teams"]["attacker"]["scripted_copies"] == 1


def test_table3_mix_row_is_a_valid_team_config() -> None:
    """``maddpg_tuned_mix``'s overrides on zoo_configs/teams.yml script half of the 16 copies with rule attackers."""
    from sb3_marl.experiments.table3.grid import table2_method
    from sb3_marl.experiments.table3.rows import TEAM_ROWS

    row = TEAM_ROWS["maddpg_tuned_mix"]
    overrides = {k: v for k, v in row.hyperparams.items() if k != "defender.init_actor_from"}
    root = Path(__file__).resolve().parents[1]
    config = load_team_hyperparams(
        root / "zoo_configs" / "teams.yml",
        "DefenseAttackTeams-6v4-v0",
        ALGOS,
        team_names=["attacker", "defender"],
        overrides=overrides,
    )
    assert config.n_envs == 16 and config.scripted == {"attacker": ("rule", 8)}
    assert config.hyperparams["defender"]["critic_warmup"] == 100_000 and "defender" not in config.scripted
    assert row.env_kwargs == {"attacker_event_bonus": 2.0} and table2_method("maddpg_tuned_mix") == "maddpg_tuned"
