"""``experiments clone_fit``: a Table 3 row's cloned attackers, fitted as its team run starts, against its defenders."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.table2.grid import TUNED_GAME
from sb3_marl.experiments.table3.clone_fit import clone_row, evaluate_clone, render_markdown
from sb3_marl.experiments.table3.rows import TEAM_ROWS, WARM_STARTS
from sb3_marl.maddpg import MADDPG
from sb3_marl.saving import load, save_model
from sb3_marl.team_evaluation import evaluate_pairing

ROW = "tiny_ev_br"


@pytest.fixture()
def table2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A finished Table 2 ``maddpg_tuned`` 2v2 run (seed 0) with the tuned layers, and a row like
    ``maddpg_tuned_ev_br`` with a short clone."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=5, env_kwargs=dict(TUNED_GAME))
    model = MADDPG("MlpPolicy", env, seed=5, learning_starts=32, batch_size=32, policy_kwargs={"net_arch": [64, 64]})
    model.learn(96)
    run_dir = tmp_path / "runs" / "maddpg_tuned_2v2_s0"
    rel = Path("train/maddpg/DefenseAttack-2v2-v0_1/DefenseAttack-2v2-v0.zip")
    (run_dir / rel).parent.mkdir(parents=True)
    shutil.move(save_model(model, tmp_path / "defenders", env=env), run_dir / rel)
    env.close()
    (run_dir / "result.json").write_text(json.dumps({"paper_name": "maddpg_tuned", "seed": 0, "model_path": str(rel)}))
    base = TEAM_ROWS["maddpg_tuned_ev_br"]
    short = {**base.hyperparams, "attacker.clone_steps": 20, "attacker.clone_gradient_steps": 30}
    monkeypatch.setitem(TEAM_ROWS, ROW, replace(base, name=ROW, hyperparams=short))
    monkeypatch.setitem(WARM_STARTS, ROW, "maddpg_tuned")
    return tmp_path


def test_the_clone_is_fitted_as_the_run_starts_and_plays_the_row_s_defenders(table2: Path, tmp_path: Path) -> None:
    """The fit follows the row's keys (policy, data, Adam steps); the clone plays its softmax against the Table 2
    defenders' argmax; the script's reading equals a direct evaluation of that pairing."""
    record = evaluate_clone(ROW, "2v2", 0, table2, episodes=8, out=tmp_path / "zips")
    fit = record["fit"]
    assert fit["policy"] == "evasive" and fit["steps"] == 20 and fit["gradient_steps"] == 30
    assert fit["samples"] == 20 * 16 * 2  # clone steps x the block's 16 copies x 2 attackers
    assert fit["loss_after"] < fit["loss_before"]
    assert record["clone"]["actions"] == {"attacker": "softmax", "defender": "argmax"}
    assert record["script"]["actions"] == {"defender": "argmax"}
    defender = table2 / "runs" / "maddpg_tuned_2v2_s0" / "train/maddpg/DefenseAttack-2v2-v0_1/DefenseAttack-2v2-v0.zip"
    direct = evaluate_pairing(
        "DefenseAttackTeams-2v2-v0",
        "evasive",
        defender,
        n_episodes=8,
        seed=EVAL_SEED,
        env_kwargs={**TEAM_ROWS[ROW].env_kwargs, "attacker_shaping_gamma": 0.95},  # the tuned attackers' gamma
        deterministic_action={"defender": "argmax"},
    )
    assert record["script"]["MHR"] == direct["MHR"] and record["script"]["MSR"] == direct["MSR"]

    cloned = clone_row(ROW, "2v2", 0, table2, tmp_path / "again")
    attackers = load(cloned["attacker"], device="cpu")
    assert isinstance(attackers, MADDPG) and attackers.policy.deterministic_action == "softmax"
    assert cloned["fit"]["l1_after"] == pytest.approx(fit["l1_after"])  # same seed, same clone

    text = render_markdown([record], 8)
    assert f"| {ROW} | 2v2 | 0 | 640 | 30 | {fit['l1_after']:.3f} |" in text
    assert f"| {ROW} | 2v2 | 1 | {fit['l1_after']:.3f} |" in text


def test_rows_without_a_clone_are_refused(table2: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"maddpg_tuned_br: clone_fit needs a Table 3 row that clones its attackers"):
        clone_row("maddpg_tuned_br", "2v2", 0, table2, tmp_path)
