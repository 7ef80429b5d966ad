"""The attacker diagnosis (stop profile, critic against Monte Carlo action gap) on a short team run's zips."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_marl import make_vec_env
from sb3_marl.experiments.table3.attacker_diagnosis import WINDOW, diagnose, main
from sb3_marl.maddpg import MADDPG
from sb3_marl.teams import TeamModelSpec, TeamTrainer

TINY = {"learning_starts": 32, "batch_size": 32, "train_freq": 4, "buffer_size": 4000, "policy_kwargs": {"net_arch": [16]}}


def test_diagnosis_measures_stops_and_a_positive_monte_carlo_gap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One step of full thrust at the zone beats one step of ``stop`` in the Monte Carlo estimate (eq. 6 rewards
    being closer), and every window of the profile counts only active attackers."""
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=4, seed=1)
    specs = {team: TeamModelSpec(MADDPG, dict(TINY), "maddpg") for team in ("attacker", "defender")}
    trainer = TeamTrainer(env, specs, seed=1).learn(2000)
    zips = trainer.save(tmp_path, "DefenseAttackTeams-2v2-v0")
    trainer.close()
    result = diagnose(zips["attacker"], "greedy", "2v2", t0=(0, 5), copies=16, seed=3)
    profile = result["stop_profile"]
    assert [row["start"] for row in profile] == [0, 10, 20, 30]
    counts = [row["active"] for row in profile]
    assert 0 < counts[0] <= 16 * 2 * WINDOW and counts == sorted(counts, reverse=True)  # stopped attackers stay stopped
    assert all(0.0 <= row["stop_argmax"] <= 1.0 for row in profile if row["active"])
    first = result["gaps"][0]
    assert first["t0"] == 0 and first["active"] == 32
    assert first["mc"] > 2 * first["mc_se"] > 0
    assert isinstance(first["critic"], float)
    main(["--attacker", str(zips["attacker"]), "--defender", "greedy", "--copies", "4", "--t0", "1"])
    out = capsys.readouterr().out
    assert "| 0-9 |" in out and "Monte Carlo" in out
