"""The seed diagnosis of a Table 2 row: the shared training blocks, the critic's first-step values, the report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch as th
from torch import nn

from sb3_marl import make_vec_env
from sb3_marl.experiments.core.blocks import BLOCKS_FILE, TIMESTEPS, episode_blocks, load_blocks
from sb3_marl.experiments.table2 import seed_diagnosis
from sb3_marl.maddpg import MADDPG

ENV = "DefenseAttack-2v2-v0"


def test_blocks_by_agent_steps_and_by_episodes(tmp_path: Path) -> None:
    frame = pd.DataFrame({"timesteps": np.arange(1, 8) * 10, "MSR": [1, 1, 0, 0, 1, 0, 1.0]})
    by_steps = episode_blocks(frame, 3, ["MSR", "absent"], TIMESTEPS)
    assert by_steps[TIMESTEPS].tolist() == [30, 60] and by_steps["MSR"].tolist() == pytest.approx([2 / 3, 1 / 3])
    assert "absent" not in by_steps
    assert episode_blocks(frame, 3, ["MSR"])["episode"].tolist() == [3, 6]
    frame.to_csv(tmp_path / "episode_metrics.csv", index=False)
    written = load_blocks(tmp_path, 3, ["MSR"], TIMESTEPS)
    assert written is not None and (tmp_path / BLOCKS_FILE).is_file()
    (tmp_path / "episode_metrics.csv").unlink()  # a results folder keeps only the blocks
    kept = load_blocks(tmp_path, 3, ["MSR"], TIMESTEPS)
    assert kept is not None and kept["MSR"].tolist() == pytest.approx(written["MSR"].tolist())
    assert load_blocks(tmp_path / "none", 3, ["MSR"]) is None


def _model() -> MADDPG:
    env = make_vec_env(ENV, n_envs=4, seed=0)
    kwargs = {"net_arch": [16, 16], "activation_fn": nn.ReLU}
    return MADDPG("MlpPolicy", env, batch_size=32, learning_starts=64, train_freq=1, seed=0, policy_kwargs=kwargs)


def test_critic_statistics_take_the_first_step_values() -> None:
    model = _model()
    model.learn(256)
    env = make_vec_env(ENV, n_envs=4)
    figures = seed_diagnosis.critic_statistics(model, env, episodes=4, seed=7)
    env.seed(7)  # the same first joint observations and actions, straight from the critic
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        q = model.policy.critic(th.as_tensor(obs).reshape(4, 2, -1), th.as_tensor(actions).reshape(4, 2, -1))
    assert figures["q0"] == pytest.approx(float(q.mean()), rel=1e-5)
    assert figures["critic_bias"] == pytest.approx(figures["q0"] - figures["return0"], abs=1e-6)
    assert 0 <= figures["captures"] <= 2 and 0 <= figures["hits"] <= 2 and 0 <= figures["MHR"] <= figures["MSR"] <= 1


def test_report_reads_a_results_folder_without_zips(tmp_path: Path) -> None:
    for seed, (mhr, msr) in enumerate([(0.02, 0.10), (0.09, 0.40)]):
        run = tmp_path / "runs" / f"maddpg_tuned_5v3_s{seed}"
        run.mkdir(parents=True)
        (run / "result.json").write_text(json.dumps({"final_eval": {"MHR": mhr, "MSR": msr}}))
        (run / BLOCKS_FILE).write_text(f"timesteps,MHR,MSR,captures\n500000,0.2,0.5,4\n1000000,0.1,{msr},4.5\n")
        figures = {
            "MHR": mhr,
            "MSR": msr,
            "q0": 30.0,
            "return0": 28.0,
            "critic_bias": 2.0,
            "captures": 4.5,
            "hits": 0.2,
            "capture_step": 14.0,
        }
        (run / seed_diagnosis.DIAGNOSIS_FILE).write_text(json.dumps(figures))
    report = seed_diagnosis.render(tmp_path, ["maddpg_tuned", "maddpg_2updates"], "5v3").splitlines()
    rows = [line for line in report if line.startswith("| 0 ") or line.startswith("| 1 ")]
    assert rows[0].startswith("| 0 | 2.00 | 10.0 | yes | 2.00 | 10.0 | yes | ? | 50.0 | 50.0 | 10.0 | 4.50 | 14.00 | 0.20")
    assert rows[1].startswith("| 1 | 9.00 | 40.0 | **no** | 9.00 | 40.0 | **no** |") and len(rows) == 2
    assert "## `maddpg_2updates`" in report  # a row without runs: its heading and an empty table
