"""Atomic checkpoints and exact resumption (RELIABILITY.md R1-R4)."""

from __future__ import annotations

import json
import multiprocessing
import os
import random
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
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import sb3_marl.checkpoint_resume as checkpoint_resume
import sb3_marl.checkpoints as checkpoints
from sb3_marl import make_vec_env
from sb3_marl.checkpoints import (
    MANIFEST_FILE,
    MODEL_FILE,
    REPLAY_BUFFER_FILE,
    VECNORMALIZE_FILE,
    AtomicCheckpointCallback,
    CheckpointEnvMismatchError,
    CheckpointWarning,
    IncompleteCheckpointError,
    atomic_write,
    latest_valid_checkpoint,
    list_checkpoints,
    manifest_checksum,
    resume,
    sha256_file,
    verify_checkpoint,
)
from sb3_marl.evaluation import MultiAgentEvalCallback
from sb3_marl.saving import load, save_model

ROOT = Path(__file__).resolve().parents[1]
SPREAD = "mpe2/simple_spread_v3"
ENV_KWARGS = {"N": 2, "max_cycles": 10}


class Interrupted(Exception):
    """Raised by :class:`InterruptAt`: the training stops as a ``kill`` right after a checkpoint would stop it."""


class InterruptAt(BaseCallback):
    """Stop ``learn`` at the first rollout start at or after ``step`` (where the checkpoint callback saves)."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.step:
            raise Interrupted

    def _on_step(self) -> bool:
        return True


class RecordLearningRate(BaseCallback):
    """The optimizer's learning rate at each rollout start, by ``num_timesteps``."""

    def __init__(self) -> None:
        super().__init__()
        self.values: dict[int, float] = {}

    def _on_rollout_start(self) -> None:
        self.values[self.num_timesteps] = float(self.model.policy.optimizer.param_groups[0]["lr"])

    def _on_step(self) -> bool:
        return True


def spread_env(seed: int = 3, normalize: bool = False) -> VecEnv:
    env: VecEnv = make_vec_env(SPREAD, n_envs=2, seed=seed, env_kwargs=ENV_KWARGS)
    return VecNormalize(env) if normalize else env


def build(algo: str, env: VecEnv, **kwargs: Any) -> BaseAlgorithm:
    net = {"net_arch": [16]}
    if algo == "ppo":
        return PPO(
            "MlpPolicy",
            env,
            n_steps=16,
            batch_size=32,
            n_epochs=2,
            learning_rate=LinearSchedule(1e-3, 0.0, 1.0),
            seed=5,
            policy_kwargs=net,
            **kwargs,
        )
    return DQN(
        "MlpPolicy",
        env,
        learning_starts=20,
        train_freq=4,
        buffer_size=kwargs.pop("buffer_size", 500),
        batch_size=16,
        target_update_interval=40,
        learning_rate=LinearSchedule(1e-3, 0.0, 1.0),
        seed=5,
        policy_kwargs=net,
        **kwargs,
    )


def max_param_diff(a: BaseAlgorithm, b: BaseAlgorithm) -> float:
    pa, pb = a.policy.state_dict(), b.policy.state_dict()
    assert pa.keys() == pb.keys()
    return max(float((pa[k] - pb[k]).abs().max()) for k in pa)


# -------------------------------------------------------------------------------------------------------- R1
def test_checkpoint_set_is_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """R1: zip + npz buffer + JSON stats + manifest (sha256, sizes, RNG states, horizon), manifest written last;
    only the last 2 complete checkpoints kept; no temporary file left."""
    written: list[str] = []
    real_atomic_write = checkpoints.atomic_write

    def recording_atomic_write(path: str | Path, write: Any) -> Path:
        written.append(Path(path).name)
        return real_atomic_write(path, write)

    monkeypatch.setattr(checkpoints, "atomic_write", recording_atomic_write)
    env = spread_env(normalize=True)
    model = build("dqn", env)
    callback = AtomicCheckpointCallback(tmp_path, save_freq=64, save_replay_buffer=True, info={"hyperparams": {"a": 1}})
    model.learn(256, callback=callback)

    steps = [step for step, _ in list_checkpoints(tmp_path)]
    assert steps == [192, 256]  # every 64 agent-steps (64, 128, 192, 256), the last 2 kept
    assert written[:4] == [MODEL_FILE, REPLAY_BUFFER_FILE, VECNORMALIZE_FILE, MANIFEST_FILE]
    assert written.count(MANIFEST_FILE) == 4 and all(written[i] == MANIFEST_FILE for i in range(3, len(written), 4))

    path = tmp_path / "checkpoints" / "step_256"
    assert sorted(p.name for p in path.iterdir()) == sorted([MODEL_FILE, REPLAY_BUFFER_FILE, VECNORMALIZE_FILE, MANIFEST_FILE])
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    assert manifest == verify_checkpoint(path)
    assert manifest["step"] == 256 and manifest["n_timesteps"] == 256
    assert manifest["algo"] == "dqn" and manifest["env_id"] == SPREAD and manifest["hyperparams"] == {"a": 1}
    for name in (MODEL_FILE, REPLAY_BUFFER_FILE, VECNORMALIZE_FILE):
        entry = manifest["files"][name]
        assert entry == {"sha256": sha256_file(path / name), "size": (path / name).stat().st_size}
    rng = manifest["rng"]
    assert set(rng) >= {"torch", "numpy", "random", "spaces"}
    assert len(rng["numpy"]["keys"]) == 624 and len(rng["random"][1]) == 625
    assert "action_space" in rng["spaces"]
    assert not list(tmp_path.rglob("*.tmp*"))

    loaded = load(path / MODEL_FILE, env=None, device="cpu")
    assert loaded.num_timesteps == 256
    with np.load(path / REPLAY_BUFFER_FILE, allow_pickle=False) as data:
        assert data["observations"].shape[1:] == (4, 12)
    stats = json.loads((path / VECNORMALIZE_FILE).read_text())
    assert isinstance(env, VecNormalize)
    assert np.allclose(stats["obs_rms"]["mean"], np.asarray(env.obs_rms.mean))  # type: ignore[attr-defined]


def test_atomic_write_keeps_the_old_file_when_the_writer_fails(tmp_path: Path) -> None:
    target = tmp_path / "data.bin"
    target.write_bytes(b"old")

    def broken(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, broken)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.bin"]
    atomic_write(target, lambda tmp: tmp.write_bytes(b"new"))
    assert target.read_bytes() == b"new"


@pytest.mark.parametrize("damage", ["truncated zip", "no manifest", "corrupt manifest", "missing buffer"])
def test_incomplete_newest_checkpoint_is_skipped_with_a_message(tmp_path: Path, damage: str) -> None:
    model = build("dqn", spread_env())
    model.learn(128, callback=AtomicCheckpointCallback(tmp_path, save_freq=64, save_replay_buffer=True))
    older, newest = (path for _, path in list_checkpoints(tmp_path))
    if damage == "truncated zip":
        data = (newest / MODEL_FILE).read_bytes()
        (newest / MODEL_FILE).write_bytes(data[: len(data) // 2])
    elif damage == "no manifest":
        (newest / MANIFEST_FILE).unlink()
    elif damage == "corrupt manifest":
        (newest / MANIFEST_FILE).write_text('{"format": 1, "files": {')
    else:
        (newest / REPLAY_BUFFER_FILE).unlink()
    messages: list[str] = []
    assert latest_valid_checkpoint(tmp_path, report=messages.append) == older
    assert len(messages) == 1
    assert messages[0].startswith(f"checkpoint {newest} is incomplete (interrupted write?)")
    assert messages[0].endswith(f"using {older} instead")
    with pytest.warns(CheckpointWarning, match=r"is incomplete \(interrupted write\?\)"):
        assert latest_valid_checkpoint(tmp_path) == older
    with pytest.warns(CheckpointWarning, match="is incomplete"):
        resumed, remaining = resume(tmp_path, spread_env())
    assert resumed.num_timesteps == 64 and remaining == 64


# -------------------------------------------------------------------------------------------------------- R2
def _train_until_killed(run_dir: str, seed: int) -> None:
    """Child process: resume the run if it has a valid checkpoint, else start it; checkpoint every rollout."""
    th.set_num_threads(1)
    warnings.simplefilter("ignore")
    env = spread_env(seed)
    callback = AtomicCheckpointCallback(run_dir, 16, save_replay_buffer=True)
    if latest_valid_checkpoint(run_dir, report=lambda message: None) is None:
        build("dqn", env, buffer_size=400_000, device="cpu").learn(10**7, callback=callback)
    else:
        model, remaining = resume(run_dir, env, device="cpu")
        model.learn(remaining, reset_num_timesteps=False, callback=callback)


def _newest_step(run_dir: Path) -> int:
    steps = [step for step, path in list_checkpoints(run_dir) if (path / MANIFEST_FILE).is_file()]
    return max(steps, default=-1)


def test_kill_9_at_random_moments_leaves_a_valid_checkpoint(tmp_path: Path) -> None:
    """R2: 10 ``kill -9`` at random moments after a new checkpoint appeared (the replay buffer of 400k entries makes
    writing a large part of the time); after each kill the latest valid checkpoint verifies and its zip loads; the
    next process resumes from it."""
    fork = multiprocessing.get_context("fork")  # the child starts in milliseconds with everything imported
    rng = random.Random(0)
    interrupted_writes = 0
    last_step = -1
    for kill in range(10):
        before = _newest_step(tmp_path)
        child = fork.Process(target=_train_until_killed, args=(str(tmp_path), kill))
        child.start()
        deadline = time.time() + 20
        while _newest_step(tmp_path) <= before and child.is_alive() and time.time() < deadline:
            time.sleep(0.005)
        assert child.is_alive(), f"kill {kill}: the child exited with {child.exitcode}"
        time.sleep(rng.uniform(0.0, 0.4))
        assert child.pid is not None
        os.kill(child.pid, signal.SIGKILL)
        child.join()
        assert child.exitcode == -signal.SIGKILL
        leftovers = [p for p in tmp_path.rglob("*") if ".tmp" in p.name]
        unfinished = [path for _, path in list_checkpoints(tmp_path) if not (path / MANIFEST_FILE).is_file()]
        interrupted_writes += bool(leftovers or unfinished)
        messages: list[str] = []
        path = latest_valid_checkpoint(tmp_path, report=messages.append)
        assert path is not None, f"kill {kill}: no valid checkpoint"
        manifest = verify_checkpoint(path)
        assert manifest["step"] >= max(last_step, 16)  # never goes back: the kept checkpoints are complete
        last_step = manifest["step"]
        assert all("is incomplete (interrupted write?)" in message for message in messages)
        model = load(path / MODEL_FILE, env=None, device="cpu")
        assert model.num_timesteps == manifest["step"]
    print(f"{interrupted_writes}/10 kills landed during a checkpoint write; last valid step {last_step}")
    assert interrupted_writes >= 1, "no kill landed during a checkpoint write"


# -------------------------------------------------------------------------------------------------------- R3
def test_resume_continues_counters_schedule_and_tensorboard(tmp_path: Path) -> None:
    """R3: after an interruption at step N, resuming in a new env continues ``num_timesteps``, the linear learning
    rate at every step equals the uninterrupted run's, and TensorBoard writes into the same run folder."""
    n = 128
    reference = build("ppo", spread_env())
    reference_lr = RecordLearningRate()
    reference.learn(2 * n, callback=reference_lr)

    run_dir, tb = tmp_path / "run", tmp_path / "tb"
    first = build("ppo", spread_env(), tensorboard_log=str(tb))
    first_lr = RecordLearningRate()
    with pytest.raises(Interrupted):
        first.learn(2 * n, callback=CallbackList([AtomicCheckpointCallback(run_dir, n), first_lr, InterruptAt(n)]))
    tb_dir = first.logger.get_dir()
    assert tb_dir is not None

    model, remaining = resume(run_dir, spread_env(seed=11))
    assert (model.num_timesteps, remaining) == (n, n)
    assert model.logger.get_dir() == tb_dir
    resumed_lr = RecordLearningRate()
    model.learn(remaining, reset_num_timesteps=False, callback=resumed_lr)
    assert model.num_timesteps == 2 * n
    assert min(resumed_lr.values) == n
    lr = {**first_lr.values, **resumed_lr.values}
    assert lr == {step: reference_lr.values[step] for step in lr}
    assert lr[n] == pytest.approx(1e-3 * 0.5)  # last trained at step 128 of 256 (a learn(128) alone would end at 0)
    assert [p.name for p in tb.iterdir()] == [Path(tb_dir).name]
    assert len(list(Path(tb_dir).glob("events.out.tfevents.*"))) == 2


# -------------------------------------------------------------------------------------------------------- R4
@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_resume_in_process_is_bit_exact(tmp_path: Path, algo: str) -> None:
    """R4: 2N steps in one go == N steps, checkpoint, fresh model from the checkpoint (env kept, RNG restored), N more
    steps: identical parameters, for PPO and for DQN with its replay buffer; without restoring the RNG they differ."""
    n = 128
    reference = build(algo, spread_env())
    reference.learn(2 * n, callback=AtomicCheckpointCallback(tmp_path / "reference", n, save_replay_buffer=True))

    env = spread_env()
    first = build(algo, env)
    with pytest.raises(Interrupted):
        first.learn(2 * n, callback=CallbackList([AtomicCheckpointCallback(tmp_path / "split", n, True), InterruptAt(n)]))
    model, remaining = resume(tmp_path / "split", env, force_reset=False)
    assert model is not first and remaining == n
    if algo == "dqn":
        assert model.replay_buffer.pos == first.replay_buffer.pos > 0  # type: ignore[attr-defined]
    model.learn(remaining, reset_num_timesteps=False)
    assert model.num_timesteps == reference.num_timesteps == 2 * n
    assert max_param_diff(model, reference) == 0.0

    env = spread_env()
    first = build(algo, env)
    with pytest.raises(Interrupted):
        first.learn(2 * n, callback=CallbackList([AtomicCheckpointCallback(tmp_path / "no_rng", n, True), InterruptAt(n)]))
    path = latest_valid_checkpoint(tmp_path / "no_rng")
    assert path is not None
    model, _ = checkpoints.load_checkpoint(path, env, force_reset=False, restore_rng=False)
    model.learn(n, reset_num_timesteps=False)
    assert max_param_diff(model, reference) > 0.0


# ------------------------------------------------------------------------------------------------------- CLI
def run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(f"{args} exited {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def test_cli_killed_after_first_checkpoint_then_resume(tmp_path: Path) -> None:
    """``train.py --save-freq K -n 2K`` killed after its first checkpoint, then ``train.py --resume RUN_DIR``: the
    final zip is where the uninterrupted run puts it, with ``num_timesteps == 2K``; TensorBoard and the monitor
    file continue in the run's folders; ``--resume`` with another ``--algo`` or without a checkpoint exits 2."""
    k = 1280
    logs, tb = tmp_path / "logs", tmp_path / "tb"
    run_dir = logs / "ppo" / "mpe2-simple_spread_v3_1"
    command = [
        *("train.py", "--algo", "ppo", "--env", SPREAD, "-n", str(2 * k), "--seed", "1", "-f", str(logs)),
        *("--eval-freq", "-1", "--save-freq", str(k), "-tb", str(tb), "-params", "n_envs:2", "n_steps:32"),
        *("batch_size:64", "n_epochs:2", "learning_rate:lin_0.001", "--env-kwargs", "N:2", "max_cycles:10"),
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, *command], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = run_dir / "checkpoints" / f"step_{k}" / MANIFEST_FILE
    deadline = time.time() + 120
    while not first.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    _, stderr = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, f"train.py ended before the kill:\n{stderr.decode()[-2000:]}"
    final = run_dir / "mpe2-simple_spread_v3.zip"
    assert not final.exists()

    wrong = run("train.py", "--resume", str(run_dir), "--algo", "a2c", check=False)
    assert wrong.returncode == 2 and "--resume continues" in wrong.stderr and "-i ZIP" in wrong.stderr
    empty = tmp_path / "empty"
    shutil.copytree(run_dir, empty, ignore=shutil.ignore_patterns("checkpoints"))
    missing = run("train.py", "--resume", str(empty), check=False)
    assert missing.returncode == 2 and "no valid checkpoint" in missing.stderr

    resumed = run("train.py", "--resume", str(run_dir))
    assert f"Resuming {run_dir} at {k} agent-steps ({k} to go)" in resumed.stdout
    model = load(final, env=None, device="cpu")
    assert model.num_timesteps == 2 * k
    assert not (logs / "ppo" / "mpe2-simple_spread_v3_2").exists()
    assert [p.name for p in (tb / "mpe2-simple_spread_v3").iterdir()] == ["PPO_1"]
    assert len(list((tb / "mpe2-simple_spread_v3" / "PPO_1").glob("events.out.tfevents.*"))) == 2
    assert (run_dir / "monitor.csv").is_file() and (run_dir / "part1.monitor.csv").is_file()
    assert verify_checkpoint(run_dir / "checkpoints" / f"step_{2 * k}")["n_timesteps"] == 2 * k


def test_run_one_resumes_its_run_folder(tmp_path: Path) -> None:
    """``run_one --save-freq`` killed after its first checkpoint; the same command again resumes from it (same
    training folder, counters to the original ``-n``) and writes ``result.json``; ``episode_metrics.csv`` keeps the
    rows up to the checkpoint."""
    k = 1280
    out = tmp_path / "run"
    command = [
        *("-m", "sb3_marl.experiments.core.run_one", "--out", str(out), "--eval-episodes", "4", "--window", "5"),
        *("--algo", "ppo", "--env", SPREAD, "-n", str(2 * k), "--seed", "2", "--save-freq", str(k)),
        *("-params", "n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:2", "--env-kwargs", "N:2", "max_cycles:10"),
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, *command], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    train_dir = out / "train" / "ppo" / "mpe2-simple_spread_v3_1"
    first = train_dir / "checkpoints" / f"step_{k}" / MANIFEST_FILE
    deadline = time.time() + 120
    while not first.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    _, stderr = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, f"run_one ended before the kill:\n{stderr.decode()[-2000:]}"
    assert not (out / "result.json").exists()

    resumed = run(*command)
    assert f"run_one: resuming {train_dir}" in resumed.stdout
    result = json.loads((out / "result.json").read_text())
    assert result["timesteps"] == result["requested_timesteps"] == 2 * k
    assert not (out / "train" / "ppo" / "mpe2-simple_spread_v3_2").exists()
    steps = [int(line.split(",")[0]) for line in (out / "episode_metrics.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[0] <= k < steps[-1]


def test_resumed_evaluation_history_keeps_the_runs_best(tmp_path: Path) -> None:
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=1, seed=0)
    np.savez(
        tmp_path / "evaluations.npz",
        timesteps=[100, 200, 300],
        results=[[1.0, 3.0], [5.0, 7.0], [50.0, 50.0]],  # step 300 is after the checkpoint: lost with the stretch
        ep_lengths=[[40, 40]] * 3,
    )
    callback = MultiAgentEvalCallback(env, log_path=str(tmp_path), eval_freq=10)
    assert callback.restore_history(up_to_step=200) == 2
    assert callback.evaluations_timesteps == [100, 200] and callback.best_mean_reward == 6.0
    assert MultiAgentEvalCallback(env, log_path=str(tmp_path / "none"), eval_freq=10).restore_history(200) == 0
    env.close()


# ------------------------------------------------------------------------------------ self-checking manifest
def _rehash(path: Path) -> None:
    """Record every file of a checkpoint as it is now (as if it had been broken before it was hashed)."""
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    for name in manifest["files"]:
        manifest["files"][name] = {"sha256": sha256_file(path / name), "size": (path / name).stat().st_size}
    manifest["checksum"] = manifest_checksum(manifest)
    (path / MANIFEST_FILE).write_text(json.dumps(manifest))


def _two_checkpoints(run_dir: Path) -> tuple[Path, Path]:
    model = build("dqn", spread_env())
    model.learn(128, callback=AtomicCheckpointCallback(run_dir, save_freq=64, save_replay_buffer=True))
    older, newest = (path for _, path in list_checkpoints(run_dir))
    return older, newest


@pytest.mark.parametrize("edit", ["horizon", "no checksum", "format 1"])
def test_edited_manifest_is_refused_and_the_previous_checkpoint_used(tmp_path: Path, edit: str) -> None:
    """The manifest carries the sha256 of its canonical JSON: an edit without it (the horizon raised), a manifest
    without a checksum or of format 1 (before checksums) do not verify, and the previous checkpoint is used."""
    older, newest = _two_checkpoints(tmp_path)
    manifest = json.loads((newest / MANIFEST_FILE).read_text())
    assert manifest["format"] == 2 and manifest["checksum"] == manifest_checksum(manifest)
    if edit == "horizon":
        manifest["n_timesteps"] = 3 * manifest["n_timesteps"]
    elif edit == "no checksum":
        del manifest["checksum"]
    else:
        manifest["format"] = 1
        del manifest["checksum"]
    (newest / MANIFEST_FILE).write_text(json.dumps(manifest))
    with pytest.raises(IncompleteCheckpointError, match="checksum" if edit != "format 1" else "format-2"):
        verify_checkpoint(newest)
    messages: list[str] = []
    assert latest_valid_checkpoint(tmp_path, report=messages.append) == older
    assert len(messages) == 1 and messages[0].endswith(f"using {older} instead")
    manifest["checksum"] = manifest_checksum(manifest)  # recomputed by hand: the manifest verifies again
    if edit == "horizon":
        (newest / MANIFEST_FILE).write_text(json.dumps(manifest))
        assert latest_valid_checkpoint(tmp_path, report=messages.append) == newest


@pytest.mark.parametrize("victim", [MODEL_FILE, REPLAY_BUFFER_FILE, "metadata step"])
def test_file_broken_before_it_was_hashed_is_skipped(tmp_path: Path, victim: str) -> None:
    """A file whose hash matches but which does not open as what it is (a truncated zip or npz, a model zip of
    another step) fails the verification; latest_valid_checkpoint and resume fall back to the previous checkpoint."""
    older, newest = _two_checkpoints(tmp_path)
    if victim == "metadata step":
        shutil.copyfile(older / MODEL_FILE, newest / MODEL_FILE)  # a valid zip, of step 64
        expected = "metadata records step 64"
    else:
        data = (newest / victim).read_bytes()
        (newest / victim).write_bytes(data[: len(data) // 2])
        expected = f"{victim} is damaged"
    _rehash(newest)
    with pytest.raises(IncompleteCheckpointError, match=expected):
        verify_checkpoint(newest)
    messages: list[str] = []
    model, remaining = resume(tmp_path, spread_env(), report=messages.append)
    assert (model.num_timesteps, remaining) == (64, 64)
    assert len(messages) == 1 and expected in messages[0] and messages[0].endswith(f"using {older} instead")


def test_resume_skips_a_checkpoint_that_verifies_but_does_not_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Damage the verification cannot see (here: the loader raising as torch does for a broken tensor archive) is
    reported and the previous checkpoint loaded; an env that does not fit the checkpoint is not skipped over."""
    older, newest = _two_checkpoints(tmp_path)
    real_load = checkpoint_resume.load

    def failing_load(path: Path, *args: Any, **kwargs: Any) -> BaseAlgorithm:
        if Path(path).parent == newest:
            raise RuntimeError("PytorchStreamReader failed reading zip archive")
        return real_load(path, *args, **kwargs)

    monkeypatch.setattr(checkpoint_resume, "load", failing_load)
    messages: list[str] = []
    model, remaining = resume(tmp_path, spread_env(), report=messages.append)
    assert (model.num_timesteps, remaining) == (64, 64)
    assert (
        len(messages) == 1 and "does not load (RuntimeError" in messages[0] and messages[0].endswith(f"using {older} instead")
    )
    with pytest.raises(CheckpointEnvMismatchError, match="env is normalized"):
        resume(tmp_path, spread_env(normalize=True), report=messages.append)


def test_save_model_replaces_the_zip_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """save_model completes the zip in a temporary file and renames it: a save that fails halfway leaves the
    previous zip as it was and no temporary file."""
    model = build("ppo", spread_env())
    target = save_model(model, tmp_path / "final")
    assert target == tmp_path / "final.zip"
    before = target.read_bytes()

    def half_save(path: Any, *args: Any, **kwargs: Any) -> None:
        Path(path).write_bytes(b"PK\x03\x04 half a zip")
        raise OSError("killed")

    monkeypatch.setattr(model, "save", half_save)
    with pytest.raises(OSError, match="killed"):
        save_model(model, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["final.zip"]
    assert load(target, env=None, device="cpu").num_timesteps == 0
