"""Atomic checkpoints and exact resumption of team runs (two models learning in one env)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from stable_baselines3 import PPO
from team_interrupts import InterruptAfterCheckpoint, Interrupted

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.checkpoints import MANIFEST_FILE, CheckpointWarning, latest_valid_checkpoint, list_checkpoints, load_checkpoint
from sb3_marl.maddpg import MADDPG
from sb3_marl.saving import load
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.team_checkpoints import TeamCheckpointer, resume_teams, verify_team_checkpoint

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY = {"learning_starts": 64, "batch_size": 32, "train_freq": 1, "buffer_size": 4000, "policy_kwargs": {"net_arch": [16]}}
SLOTS = 2 * 4  # 2 copies x 4 agents: agent-steps of the shared env per env step


def specs(defender: str = "maddpg") -> dict[str, TeamModelSpec]:
    if defender == "ppo":
        ppo = {"n_steps": 8, "batch_size": 16, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
        return {"attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"), "defender": TeamModelSpec(PPO, ppo, "ppo")}
    return {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
        "defender": TeamModelSpec(MADDPG, {**TINY, "local_critic": True}, "ddpg"),
    }


def trainer_for(seed: int = 0, defender: str = "maddpg") -> TeamTrainer:
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=seed), specs(defender), seed=seed)


def callbacks(checkpointer: TeamCheckpointer, interrupt: bool = False) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for team, callback in checkpointer.callbacks().items():
        out[team] = [callback, InterruptAfterCheckpoint(checkpointer)] if interrupt else [callback]
    return out


def max_param_diff(a: TeamTrainer, b: TeamTrainer) -> float:
    diffs = []
    for team in a.teams:
        pa, pb = a.models[team].policy.state_dict(), b.models[team].policy.state_dict()
        assert pa.keys() == pb.keys()
        diffs += [float((pa[k] - pb[k]).abs().max()) for k in pa]
    return max(diffs)


@pytest.mark.parametrize("defender", ["maddpg", "ppo"])
def test_checkpoint_holds_both_teams_and_resume_is_exact(tmp_path: Path, defender: str) -> None:
    """A team checkpoint holds each team's zip (+ buffer for off-policy) and one manifest that verifies, both teams at
    its step; N steps, interrupt, resume from the checkpoint in the same env (RNG restored), the rest: the counters
    and every parameter equal the uninterrupted run's; both teams continue over the original horizon."""
    horizon, freq = 400 * SLOTS, 150 * SLOTS
    reference = trainer_for(defender=defender)
    ref_ckpt = TeamCheckpointer(reference, tmp_path / "reference", freq)
    reference.learn(horizon, callbacks=callbacks(ref_ckpt))
    ref_ckpt.save_final()
    assert [p.name for _, p in list_checkpoints(tmp_path / "reference")][-1] == f"step_{horizon}"

    split = trainer_for(defender=defender)
    checkpointer = TeamCheckpointer(split, tmp_path / "split", freq)
    with pytest.raises(Interrupted):
        split.learn(horizon, callbacks=callbacks(checkpointer, interrupt=True))
    (path,) = checkpointer.saved
    manifest = verify_team_checkpoint(path)
    step = manifest["step"]
    assert step >= freq and step % SLOTS == 0 and manifest["env_steps"] == split.stepper.n_steps == step // SLOTS
    names = {p.name for p in path.iterdir()}
    expected = {"attacker_model.zip", "attacker_replay_buffer.npz", "defender_model.zip", MANIFEST_FILE}
    if defender == "maddpg":
        expected.add("defender_replay_buffer.npz")
    assert names == expected and set(manifest["files"]) == expected - {MANIFEST_FILE}
    assert manifest["n_timesteps"] == horizon and manifest["algo"] == "teams" and manifest["env_id"] == ENV_ID
    assert {t: e["algo"] for t, e in manifest["teams"].items()} == {
        "attacker": "maddpg",
        "defender": "ddpg" if defender == "maddpg" else "ppo",
    }
    assert {t: e["num_timesteps"] for t, e in manifest["teams"].items()} == {"attacker": step // 2, "defender": step // 2}
    assert {"torch", "numpy", "random"} <= set(manifest["rng"])

    trainer, resumed_manifest = resume_teams(tmp_path / "split", split.env, force_reset=False)
    assert resumed_manifest["step"] == step
    assert all(m is not split.models[t] and m.num_timesteps == step // 2 for t, m in trainer.models.items())
    assert trainer.models["attacker"].replay_buffer.pos == split.models["attacker"].replay_buffer.pos > 0  # type: ignore[attr-defined]
    resumed_ckpt = TeamCheckpointer(trainer, tmp_path / "split", freq)
    trainer.learn(horizon, callbacks=callbacks(resumed_ckpt), reset_num_timesteps=False)
    for team in trainer.teams:
        model = trainer.models[team]
        assert model.num_timesteps == reference.models[team].num_timesteps == horizon // 2
        assert model._total_timesteps == horizon // 2  # the original horizon: schedules continue
        assert model._episode_num == reference.models[team]._episode_num
    assert trainer.stepper.n_steps == reference.stepper.n_steps
    assert max_param_diff(trainer, reference) == 0.0
    resumed_ckpt.save_final()
    steps = [s for s, _ in list_checkpoints(tmp_path / "split")]
    assert steps == [s for s, _ in list_checkpoints(tmp_path / "reference")]  # same checkpoint steps, last 2 kept


def test_damaged_team_checkpoint_is_skipped(tmp_path: Path) -> None:
    """A newest checkpoint with a missing or corrupted team file does not verify: latest_valid_checkpoint falls back
    to the older one, with a message; a single-model resume of a team checkpoint names the right command."""
    trainer = trainer_for(seed=1)
    checkpointer = TeamCheckpointer(trainer, tmp_path, 40 * SLOTS)
    trainer.learn(130 * SLOTS, callbacks=callbacks(checkpointer))
    older, newest = checkpointer.saved[-2:]
    assert latest_valid_checkpoint(tmp_path) == newest
    for damage in ("missing", "corrupt"):
        shutil.copytree(newest, tmp_path / "backup")
        victim = newest / ("defender_model.zip" if damage == "missing" else "attacker_replay_buffer.npz")
        if damage == "missing":
            victim.unlink()
        else:
            data = bytearray(victim.read_bytes())
            data[len(data) // 2] ^= 0xFF
            victim.write_bytes(bytes(data))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert latest_valid_checkpoint(tmp_path) == older
        (message,) = [str(w.message) for w in caught if issubclass(w.category, CheckpointWarning)]
        assert victim.name in message and f"using {older} instead" in message
        shutil.rmtree(newest)
        shutil.move(tmp_path / "backup", newest)
    with pytest.raises(ValueError, match=r"team checkpoint.*--algo teams --resume"):
        load_checkpoint(newest)


# ------------------------------------------------------------------------------------------------------- CLI
TINY_PARAMS = [
    *("n_envs:2", "attacker.learning_starts:64", "defender.learning_starts:64", "attacker.batch_size:32"),
    *("defender.batch_size:32", "attacker.buffer_size:4000", "defender.buffer_size:4000"),
]


def run(*argv: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, *argv], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(f"{argv} exited {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def kill_after_first_checkpoint(command: list[str], manifest: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, *command], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not manifest.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    _, stderr = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, f"ended before the kill:\n{stderr.decode()[-2000:]}"


def test_cli_team_run_killed_then_resumed(tmp_path: Path) -> None:
    """``train.py --algo teams --save-freq K -n 3K`` killed after its first checkpoint; ``--resume RUN_DIR`` trains
    both teams to the original horizon in the same folder; other defining flags or no checkpoint: exit 2."""
    k = 800 * SLOTS // 4
    logs = tmp_path / "logs"
    run_dir = logs / "teams" / f"{ENV_ID}_1"
    command = [
        *("train.py", "--algo", "teams", "--env", ENV_ID, "-n", str(3 * k), "--seed", "3", "-f", str(logs)),
        *("--save-freq", str(k), "-params", *TINY_PARAMS),
    ]
    kill_after_first_checkpoint(command, run_dir / "checkpoints" / f"step_{k}" / MANIFEST_FILE)
    assert not (run_dir / f"{ENV_ID}_attacker.zip").exists()

    wrong = run("train.py", "--resume", str(run_dir), "-n", str(5 * k), check=False)
    assert wrong.returncode == 2 and "--resume continues" in wrong.stderr
    empty = tmp_path / "empty"
    shutil.copytree(run_dir, empty, ignore=shutil.ignore_patterns("checkpoints"))
    missing = run("train.py", "--resume", str(empty), check=False)
    assert missing.returncode == 2 and "no valid checkpoint" in missing.stderr

    resumed = run("train.py", "--resume", str(run_dir))
    assert f"Resuming {run_dir} at {k} agent-steps ({2 * k} to go)" in resumed.stdout
    for team in ("attacker", "defender"):
        assert load(run_dir / f"{ENV_ID}_{team}.zip", device="cpu").num_timesteps == 3 * k // 2
    assert not (logs / "teams" / f"{ENV_ID}_2").exists()
    final = verify_team_checkpoint(run_dir / "checkpoints" / f"step_{3 * k}")
    assert final["n_timesteps"] == 3 * k and (run_dir / "part1.monitor.csv").is_file()
    assert len((run_dir / ENV_ID / "command.txt").read_text().splitlines()) == 2


def test_run_teams_resumes_its_run_folder(tmp_path: Path) -> None:
    """``run_teams --save-freq`` killed after its first checkpoint; the same command resumes (``resumed_from`` in
    result.json, counters to the original ``-n``); ``episode_metrics.csv`` keeps the rows up to the checkpoint; the
    checkpoints are deleted once result.json is written."""
    k = 800 * SLOTS // 4
    out = tmp_path / "run"
    command = [
        *("-m", "sb3_marl.experiments.table3.run_teams", "--out", str(out), "--eval-episodes", "4", "--window", "5"),
        *("--algo", "teams", "--env", ENV_ID, "-n", str(2 * k), "--seed", "2", "--save-freq", str(k)),
        *("-params", *TINY_PARAMS),
    ]
    train_dir = out / "train" / "teams" / ENV_ID
    kill_after_first_checkpoint(command, train_dir / "checkpoints" / f"step_{k}" / MANIFEST_FILE)
    assert not (out / "result.json").exists()
    resumed = run(*command)
    assert f"run_teams: resuming {train_dir}" in resumed.stdout
    result = json.loads((out / "result.json").read_text())
    assert result["resumed_from"] == k and result["timesteps"] == result["requested_timesteps"] == 2 * k
    assert result["team_timesteps"] == {"attacker": k, "defender": k}
    steps = [int(line.split(",")[0]) for line in (out / "episode_metrics.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[0] <= k // 2 < steps[-1]
    assert np.isfinite(result["final_eval"]["MHR"])
    assert not (train_dir / "checkpoints").exists()  # a finished run drops its checkpoints (the zips stay)
    assert (train_dir / f"{ENV_ID}_defender.zip").is_file()
