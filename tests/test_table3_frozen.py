"""
Table 3's frozen defenders (the ``_br`` rows) are the trainer's ``frozen`` mode, the committed run records of the former
recipes are read as runs of today's rows, and ``see_opponents`` is read as the former name of
``critic_sees_opponents``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import pytest
import torch as th
from hostile import assert_refused, run_entry
from test_learner_reference_run import TEAM_RUNS
from test_team_reference_run import TINY, short_run

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.cli.train_teams import team_specs
from sb3_marl.config import ConfigError, load_team_hyperparams
from sb3_marl.experiments.table2.grid import TUNED_GAME
from sb3_marl.experiments.table3.former import FORMER_OVERRIDES, current_overrides, former_notes
from sb3_marl.experiments.table3.rows import FROZEN, RECIPES, TEAM_ROWS
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.saving import load, save_model
from sb3_marl.teams import TeamTrainer

ROOT = Path(__file__).resolve().parents[1]
TEAMS_FILE = ROOT / "zoo_configs" / "teams.yml"
ENV_ID = "DefenseAttackTeams-2v2-v0"
FROZEN_ROWS = [recipe.name for recipe in RECIPES if recipe.defenders == FROZEN]


def test_the_frozen_recipes_write_frozen_true() -> None:
    """Every ``_br`` row, and only they, freezes the defenders with the team key ``frozen: true`` (no critic warm-up
    stands in for it), and its config loads to a run whose frozen team is the defenders."""
    assert FROZEN_ROWS == [name for name in TEAM_ROWS if name.endswith("_br")] and len(FROZEN_ROWS) == 9
    for name in FROZEN_ROWS:
        row = TEAM_ROWS[name]
        assert row.hyperparams["defender.frozen"] is True and "defender.critic_warmup" not in row.hyperparams
        overrides = {**row.hyperparams, "env_kwargs": dict(row.env_kwargs), "defender.init_actor_from": "table2.zip"}
        config = load_team_hyperparams(TEAMS_FILE, ENV_ID, ALGOS, team_names=["attacker", "defender"], overrides=overrides)
        assert config.frozen == frozenset({"defender"}) and "critic_warmup" not in config.hyperparams["defender"]
        assert config.saved["teams"]["defender"]["frozen"] is True
    assert not any(row.hyperparams.get("defender.frozen") for name, row in TEAM_ROWS.items() if name not in FROZEN_ROWS)


def _table2_defenders(path: Path) -> Path:
    """:return: a tiny Table 2-like defenders' MADDPG zip (rule attackers), a few gradient steps in"""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=5, env_kwargs=dict(TUNED_GAME))
    model = MADDPG(
        "MlpPolicy", env, seed=5, learning_starts=32, batch_size=16, buffer_size=2000, policy_kwargs={"net_arch": [16]}
    )
    model.learn(160)
    zip_path = save_model(model, path, env=env)
    env.close()
    return zip_path


def _state(model: Any) -> dict[str, th.Tensor]:
    return {name: tensor.detach().clone() for name, tensor in model.policy.state_dict().items()}


def test_a_frozen_recipe_run_leaves_the_defenders_bit_identical(tmp_path: Path) -> None:
    """A short team run of ``maddpg_tuned_br`` (its overrides on the tiny block, the defenders warm-started from a Table
    2-like zip): every defender parameter (actor, critic, both targets) ends bit-identical to its start and the
    actor to the zip's, the defenders took no gradient step and stored nothing, while the attackers learned."""
    source = _table2_defenders(tmp_path / "DefenseAttack-2v2-v0")
    row = TEAM_ROWS["maddpg_tuned_br"]
    overrides = {**TINY, **row.hyperparams, "env_kwargs": dict(row.env_kwargs), "defender.init_actor_from": str(source)}
    config = load_team_hyperparams(TEAMS_FILE, ENV_ID, ALGOS, team_names=["attacker", "defender"], overrides=overrides)
    env = make_vec_env(ENV_ID, n_envs=config.n_envs, seed=1, env_kwargs=config.env_kwargs)
    trainer = TeamTrainer(env, team_specs(config), seed=1)
    try:
        start = {team: _state(model) for team, model in trainer.models.items()}
        assert trainer.frozen == {"defender"} and any(key.startswith("critic.") for key in start["defender"])
        trainer.learn(120 * env.num_envs)
        attacker, defender = trainer.models["attacker"], trainer.models["defender"]
        after = defender.policy.state_dict()
        assert after.keys() == start["defender"].keys()
        for name, tensor in start["defender"].items():
            assert th.equal(after[name], tensor), name
        for name, tensor in load(source, device="cpu").policy.state_dict().items():
            if name.split(".")[0] in ("actor", "actor_target"):
                assert th.equal(after[name], tensor), name
        assert defender._n_updates == 0 and defender.replay_buffer.pos == 0  # type: ignore[attr-defined]
        assert attacker._n_updates > 0
        assert any(not th.equal(t, start["attacker"][k]) for k, t in attacker.policy.state_dict().items())
    finally:
        trainer.close()


def _records() -> list[dict[str, Any]]:
    paths = sorted((ROOT / "results").glob("**/runs/teams_*/result.json"))
    assert paths
    return [json.loads(path.read_text()) for path in paths]


def test_the_committed_records_are_runs_of_todays_rows() -> None:
    """Read through the former overrides, every committed team run records its row's overrides of today (the grid
    adds the warm start's zip), so the grid counts it as that row's run; the ``_br`` records are the former frozen
    defenders and the report says how they differ."""
    records = _records()
    for record in records:
        recorded = {k: v for k, v in record["hyperparams"].items() if k != "defender.init_actor_from"}
        assert current_overrides(recorded) == dict(TEAM_ROWS[record["paper_name"]].hyperparams), record["paper_name"]
    frozen_before = [r for r in records if FORMER_OVERRIDES[0].held_by(r["hyperparams"])]
    assert frozen_before and {r["paper_name"] for r in frozen_before} <= set(FROZEN_ROWS)
    (note,) = former_notes(records)
    assert note.startswith(f"{len(frozen_before)} run(s) here (of `") and "`maddpg_tuned_br`" in note
    assert "predate `defender.frozen: true`" in note and "(`critic_warmup: 10**12`)" in note
    assert current_overrides({"defender.critic_warmup": 100_000}) == {"defender.critic_warmup": 100_000}


def test_see_opponents_is_read_as_its_new_name_with_a_warning() -> None:
    """``teams.<team>.see_opponents`` loads with a FutureWarning naming ``critic_sees_opponents``, and a run with the
    new name is the pinned run of the old one; ``critic_sees_opponents`` alone warns of nothing."""
    with pytest.warns(FutureWarning, match=r"teams\.defender\.see_opponents was renamed critic_sees_opponents"):
        load_team_hyperparams(TEAMS_FILE, ENV_ID, ALGOS, overrides={"defender.see_opponents": False})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        config = load_team_hyperparams(TEAMS_FILE, ENV_ID, ALGOS, overrides={"defender.critic_sees_opponents": False})
    assert config.hyperparams["defender"]["critic_sees_opponents"] is False
    _, (attacker, defender) = TEAM_RUNS["own_team_critic"]  # pinned with defender.see_opponents: false
    assert short_run({"defender.critic_sees_opponents": False}) == {"attacker": attacker, "defender": defender}


def test_both_names_with_other_values_are_refused(tmp_path: Path) -> None:
    overrides = {"defender.see_opponents": False, "defender.critic_sees_opponents": True}
    with pytest.raises(ConfigError, match=r"teams\.defender\.see_opponents was renamed critic_sees_opponents.*keep only"):
        load_team_hyperparams(TEAMS_FILE, ENV_ID, ALGOS, overrides=overrides)
    args = ["--algo", "teams", "--env", ENV_ID, "-n", "64", "-f", "logs", "-params"]
    outcome = run_entry(
        [str(ROOT / "train.py"), *args, "defender.see_opponents:false", "defender.critic_sees_opponents:true"], tmp_path
    )
    assert_refused(outcome, tmp_path, must_mention="keep only critic_sees_opponents")
