"""``experiments reevaluate``: a finished MADDPG run evaluated again with another deterministic action."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from stable_baselines3 import PPO

from sb3_marl import MADDPG, make_vec_env
from sb3_marl.experiments.cli import main
from sb3_marl.experiments.core.run_base import RESULT_FILE, write_json
from sb3_marl.experiments.core.run_one import evaluate_final
from sb3_marl.experiments.table3.reevaluate import reevaluate
from sb3_marl.saving import save_model

ENV = "DefenseAttack-2v2-v0"


def finished_run(tmp_path: Path, model: MADDPG | PPO) -> Path:
    """A run folder as run_one leaves it: the zip and a result.json with its deterministic evaluation."""
    run = tmp_path / "run"
    run.mkdir()
    zip_path = save_model(model, run / "model")
    final = evaluate_final(zip_path, ENV, 20, 123)
    write_json(run / RESULT_FILE, {"env_id": ENV, "model_path": zip_path.name, "final_eval": final})
    return run


def test_reevaluate_keeps_both_evaluations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    env = make_vec_env(ENV, n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, learning_starts=32, batch_size=32, buffer_size=2000, seed=0, device="cpu")
    model.learn(800)
    run = finished_run(tmp_path, model)
    softmax = json.loads((run / RESULT_FILE).read_text())["final_eval"]
    assert softmax["deterministic_action"] == "softmax" and softmax["episodes"] == 20

    assert main(["reevaluate", str(run), "--deterministic-action", "argmax"]) == 0
    result = json.loads((run / RESULT_FILE).read_text())
    assert set(result["final_eval_by_action"]) == {"softmax", "argmax"}
    assert result["final_eval_by_action"]["softmax"] == softmax
    argmax = result["final_eval"]
    assert argmax == result["final_eval_by_action"]["argmax"] and argmax["deterministic_action"] == "argmax"
    direct = evaluate_final(run / "model.zip", ENV, 20, 123, deterministic_action="argmax")
    assert (argmax["MHR"], argmax["MSR"], argmax["mean_return"]) == (direct["MHR"], direct["MSR"], direct["mean_return"])
    assert argmax["mean_return"] != softmax["mean_return"]  # the actions really differ
    assert "argmax MHR" in capsys.readouterr().out

    reevaluate(run, "softmax")  # back: the stored evaluation is reused, not recomputed
    assert json.loads((run / RESULT_FILE).read_text())["final_eval"] == softmax


def test_reevaluate_refuses_other_algorithms_and_unfinished_runs(tmp_path: Path) -> None:
    env = make_vec_env(ENV, n_envs=2, seed=0)
    run = finished_run(tmp_path, PPO("MlpPolicy", env, n_steps=16, batch_size=32, seed=0, device="cpu"))
    with pytest.raises(ValueError, match="applies to MADDPG models, this is a PPO"):
        reevaluate(run, "argmax")
    assert main(["reevaluate", str(tmp_path / "missing"), "--deterministic-action", "argmax"]) == 1


def test_table2_lists_both_actions_of_reevaluated_runs() -> None:
    from sb3_marl.experiments.table2.report import deterministic_action_section

    def result(seed: int, softmax: float, argmax: float) -> dict:
        evals = {"softmax": {"MHR": softmax, "MSR": 2 * softmax}, "argmax": {"MHR": argmax, "MSR": 2 * argmax}}
        return {"scenario": "5v3", "paper_name": "maddpg_tuned", "seed": seed, "final_eval_by_action": evals}

    assert deterministic_action_section([{"scenario": "5v3", "paper_name": "maddpg_tuned"}], ["5v3"], ["maddpg_tuned"]) == []
    lines = deterministic_action_section([result(0, 0.10, 0.06), result(1, 0.12, 0.08)], ["5v3"], ["maddpg_tuned"])
    row = next(line for line in lines if line.startswith("| 5v3 |"))
    assert row == "| 5v3 | MADDPG tuned | 2 | 7.00 ± 1.41% | 14.00 ± 2.83% | 11.00 ± 1.41% | 22.00 ± 2.83% |"


def test_an_unlabelled_evaluation_takes_the_action_of_the_run_config() -> None:
    from sb3_marl.experiments.table3.reevaluate import trained_action

    assert trained_action({"config_yml": {"policy_kwargs": {"deterministic_action": "argmax"}}}) == "argmax"
    assert trained_action({"config_yml": {"policy_kwargs": {"net_arch": [64]}}}) == "softmax"
    assert trained_action({}) == "softmax"


def test_reevaluate_a_team_run(tmp_path: Path) -> None:
    """A team run (``model_paths``): its attackers against its defenders again, every MADDPG zip with the action."""
    from sb3_marl.experiments.table3.run_teams import evaluate_team_final
    from sb3_marl.teams import TeamModelSpec, TeamTrainer

    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0)
    tiny = {"learning_starts": 32, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16]}}
    trainer = TeamTrainer(env, {t: TeamModelSpec(MADDPG, dict(tiny), "maddpg") for t in ("attacker", "defender")}, seed=0)
    trainer.learn(2 * 4 * 40 * 4)
    run = tmp_path / "team_run"
    zips = trainer.save(run, "DefenseAttackTeams-2v2-v0")
    trainer.close()
    final = evaluate_team_final("DefenseAttackTeams-2v2-v0", zips, 20, 123)
    assert final["deterministic_action"] == {"attacker": "softmax", "defender": "softmax"}
    paths = {team: str(path.relative_to(run)) for team, path in zips.items()}
    write_json(run / RESULT_FILE, {"env_id": "DefenseAttackTeams-2v2-v0", "model_paths": paths, "final_eval": final})
    result = reevaluate(run, "argmax")
    assert set(result["final_eval_by_action"]) == {"softmax", "argmax"}
    assert result["final_eval"]["deterministic_action"] == {"attacker": "argmax", "defender": "argmax"}
    direct = evaluate_team_final("DefenseAttackTeams-2v2-v0", zips, 20, 123, deterministic_action="argmax")
    assert (result["final_eval"]["MHR"], result["final_eval"]["mean_return"]) == (direct["MHR"], direct["mean_return"])
    assert direct["mean_return"] != final["mean_return"]
