"""A frozen team (``teams.<team>.frozen: true``): its model plays in the team run but never learns."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch as th
import yaml
from stable_baselines3 import PPO
from team_interrupts import InterruptAfterCheckpoint, Interrupted

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.cli.train_teams import team_specs
from sb3_marl.config import ConfigError
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.schema import load_team_hyperparams
from sb3_marl.teams.team_checkpoints import TeamCheckpointer, resume_teams, verify_team_checkpoint

ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 32,
    "batch_size": 16,
    "train_freq": 2,
    "buffer_size": 2000,
    "policy_kwargs": {"net_arch": [16]},
}
PPO_TINY: dict[str, Any] = {"n_steps": 8, "batch_size": 16, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
SLOTS = 2 * 4  # 2 copies x 4 agents


def trainer_for(defender: str, seed: int = 2) -> TeamTrainer:
    """:return: learning MADDPG attackers against frozen defenders (a MADDPG or a PPO model)"""
    model = TeamModelSpec(MADDPG, dict(TINY), "maddpg", frozen=True)
    if defender == "ppo":
        model = TeamModelSpec(PPO, dict(PPO_TINY), "ppo", frozen=True)
    specs = {"attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"), "defender": model}
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=seed), specs, seed=seed)


def snapshot(model: Any) -> dict[str, th.Tensor]:
    return {name: tensor.detach().clone() for name, tensor in model.policy.state_dict().items()}


def same(before: dict[str, th.Tensor], model: Any) -> bool:
    after = model.policy.state_dict()
    return before.keys() == after.keys() and all(th.equal(before[name], after[name]) for name in before)


@pytest.mark.parametrize("defender", ["maddpg", "ppo"])
def test_frozen_team_plays_but_never_learns(defender: str) -> None:
    """After a short run the frozen defenders' parameters (actor, critic and their targets) are bit-identical to their
    start while the attackers' changed; the defenders played every step (their counters and episodes advanced with the
    attackers'), took no gradient step and stored nothing."""
    trainer = trainer_for(defender)
    start = {team: snapshot(model) for team, model in trainer.models.items()}
    trainer.learn(120 * SLOTS)
    attacker, frozen = trainer.models["attacker"], trainer.models["defender"]
    assert trainer.frozen == {"defender"}
    assert same(start["defender"], frozen) and not same(start["attacker"], attacker)
    assert frozen.num_timesteps == attacker.num_timesteps == 120 * SLOTS // 2
    assert len(frozen.ep_info_buffer or []) == len(attacker.ep_info_buffer or []) > 0  # the same finished episodes
    assert frozen._n_updates == 0 and attacker._n_updates > 0
    if defender == "maddpg":
        assert frozen.replay_buffer.pos == 0 and not frozen.replay_buffer.full  # type: ignore[attr-defined]
    trainer.close()


def test_frozen_team_checkpoints_and_resumes(tmp_path: Path) -> None:
    """A checkpoint records the frozen team (and writes no replay buffer for it); a run interrupted after its first
    checkpoint and resumed is frozen again and ends bit-identical to the uninterrupted run, the frozen defenders still
    at their start."""
    horizon, freq = 200 * SLOTS, 80 * SLOTS
    reference = trainer_for("maddpg")
    start = snapshot(reference.models["defender"])
    reference.learn(horizon, callbacks=TeamCheckpointer(reference, tmp_path / "reference", freq).callbacks())

    split = trainer_for("maddpg")
    checkpointer = TeamCheckpointer(split, tmp_path / "split", freq)
    interrupt = {
        team: [callback, InterruptAfterCheckpoint(checkpointer)] for team, callback in checkpointer.callbacks().items()
    }
    with pytest.raises(Interrupted):
        split.learn(horizon, callbacks=interrupt)
    (path,) = checkpointer.saved
    manifest = verify_team_checkpoint(path)
    assert {team: entry["frozen"] for team, entry in manifest["teams"].items()} == {"attacker": False, "defender": True}
    assert not (path / "defender_replay_buffer.npz").exists() and (path / "attacker_replay_buffer.npz").is_file()

    resumed, _ = resume_teams(tmp_path / "split", split.env, force_reset=False)
    assert resumed.frozen == {"defender"}
    resumed.learn(
        horizon, callbacks=TeamCheckpointer(resumed, tmp_path / "split", freq).callbacks(), reset_num_timesteps=False
    )
    assert same(start, resumed.models["defender"]) and same(start, reference.models["defender"])
    assert same(snapshot(reference.models["attacker"]), resumed.models["attacker"])
    assert resumed.models["defender"].num_timesteps == reference.models["defender"].num_timesteps == horizon // 2
    reference.close()
    resumed.close()


def test_frozen_is_a_team_key(tmp_path: Path) -> None:
    """``frozen`` is a team key (not an algorithm's), a boolean, kept in the saved block only when true, and settable
    with ``-params defender.frozen:true``; the trainer built from the block freezes that team."""
    path = tmp_path / "teams.yml"
    block = {"n_envs": 2, "n_timesteps": 64, "teams": {"attacker": {"algo": "maddpg"}, "defender": {"algo": "maddpg"}}}
    path.write_text(yaml.safe_dump({"default": block}))
    config = load_team_hyperparams(path, ENV_ID, ALGOS, overrides={"defender.frozen": True})
    assert config.frozen == frozenset({"defender"}) and "frozen" not in config.hyperparams["defender"]
    assert config.saved["teams"]["defender"]["frozen"] is True and "frozen" not in config.saved["teams"]["attacker"]
    assert {team: spec.frozen for team, spec in team_specs(config).items()} == {"attacker": False, "defender": True}
    assert (
        "frozen"
        not in load_team_hyperparams(path, ENV_ID, ALGOS, overrides={"defender.frozen": False}).saved["teams"]["defender"]
    )
    with pytest.raises(ConfigError, match=r"block 'default.teams.defender': frozen must be true or false, got 'yes'"):
        load_team_hyperparams(path, ENV_ID, ALGOS, overrides={"defender.frozen": "yes"})
