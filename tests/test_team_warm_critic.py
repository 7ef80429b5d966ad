"""Full warm start of a team's MADDPG (``init_critic: true`` with ``see_opponents: false``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
import yaml

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.config import ConfigError, load_team_hyperparams
from sb3_marl.experiments.grid import TUNED_GAME
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.saving import load, save_model
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.warm_start import WarmStartError

ROOT = Path(__file__).resolve().parents[1]
TEAMS_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 32,
    "batch_size": 32,
    "train_freq": 1,
    "buffer_size": 2000,
    "policy_kwargs": {"net_arch": [16]},
}


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny Table 2-like defenders' MADDPG (rule attackers), trained a few gradient steps and saved."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=5, env_kwargs=dict(TUNED_GAME))
    model = MADDPG("MlpPolicy", env, seed=5, **TINY)
    model.learn(160)
    path = save_model(model, tmp_path_factory.mktemp("source") / "DefenseAttack-2v2-v0", env=env)
    env.close()
    return path


def trainer(init: Path | None, init_critic: bool = False, **defender: Any) -> TeamTrainer:
    env = make_vec_env(TEAMS_ID, n_envs=2, seed=0, env_kwargs=dict(TUNED_GAME))
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
        "defender": TeamModelSpec(MADDPG, {**TINY, **defender}, "maddpg", init, init_critic=init_critic),
    }
    return TeamTrainer(env, specs, seed=0)


def test_an_opponent_blind_critic_has_the_single_team_inputs(source: Path) -> None:
    """``see_opponents: false``: the team critic takes no opponent inputs and the buffer keeps none, while the
    attackers' critic (default) still sees the defenders; a short run learns."""
    run = trainer(None, see_opponents=False)
    defender, attacker = run.models["defender"], run.models["attacker"]
    assert isinstance(defender, MADDPG) and isinstance(attacker, MADDPG)
    assert defender.n_opponents == 0 and attacker.n_opponents == 2
    saved = load(source, device="cpu")
    shapes = {k: v.shape for k, v in saved.policy.state_dict().items()}
    assert {k: v.shape for k, v in defender.policy.state_dict().items()} == shapes
    run.learn(400)
    assert defender._n_updates > 0 and defender.replay_buffer.n_opponents == 0
    run.close()


def test_init_critic_copies_actor_and_critic_exactly(source: Path) -> None:
    """With ``init_critic``, every policy weight (actor, critic and both targets) equals the zip's, so the team's
    critic gives the zip's Q values on the same inputs."""
    run = trainer(source, init_critic=True, see_opponents=False)
    defender = run.models["defender"]
    saved = load(source, device="cpu")
    for key, value in saved.policy.state_dict().items():
        assert th.equal(value, defender.policy.state_dict()[key]), key
    assert run.warm_starts["defender"]["modules"] == ["actor", "actor_target", "critic", "critic_target"]
    shape = saved.observation_space.shape
    assert shape is not None
    obs = th.as_tensor(np.random.default_rng(1).normal(size=(4, 2, shape[0])), dtype=th.float32)
    actions = th.softmax(th.randn(4, 2, 5), -1)
    assert isinstance(saved, MADDPG) and isinstance(defender, MADDPG)
    th.testing.assert_close(defender.policy.critic(obs, actions), saved.policy.critic(obs, actions))
    run.close()


def test_init_critic_errors_name_the_fix(source: Path, tmp_path: Path) -> None:
    """A critic that sees the other team cannot take the zip's; ``init_critic`` needs ``init_actor_from`` and a
    boolean, and is a team key kept in the saved block."""
    with pytest.raises(WarmStartError, match=r"init_critic: this team's critic also sees the other team.*see_opponents"):
        trainer(source, init_critic=True)
    config = load_team_hyperparams(
        ROOT / "zoo_configs" / "teams.yml",
        TEAMS_ID,
        ALGOS,
        overrides={"defender.init_actor_from": str(source), "defender.init_critic": True, "defender.see_opponents": False},
    )
    assert config.init_critic == frozenset({"defender"})
    assert "init_critic" not in config.hyperparams["defender"] and config.hyperparams["defender"]["see_opponents"] is False
    assert config.saved["teams"]["defender"]["init_critic"] is True
    for block, message in (
        ({"algo": "maddpg", "init_critic": True}, r"init_critic copies the critic of init_actor_from's zip"),
        ({"algo": "maddpg", "init_actor_from": str(source), "init_critic": "yes"}, r"init_critic must be true or false"),
    ):
        bad = tmp_path / "teams.yml"
        bad.write_text(
            yaml.safe_dump({TEAMS_ID: {"n_timesteps": 10, "teams": {"attacker": {"algo": "maddpg"}, "defender": block}}})
        )
        with pytest.raises(ConfigError, match=message):
            load_team_hyperparams(bad, TEAMS_ID, ALGOS)
