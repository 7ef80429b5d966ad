"""
Distributed grids and tuning on Optuna (RELIABILITY.md 2.6: D1-D3, and C4 for ``train.py --optimize``).

The PostgreSQL tests need ``SB3_MARL_TEST_POSTGRES_URL`` (``.ci/run`` starts a server on 127.0.0.1 and sets it,
with ``SB3_MARL_REQUIRE_POSTGRES=1``, which turns a missing URL into a failure). Locally::

    eval "$(python sb3_marl/experiments/local_postgres.py start --dir /tmp/sb3-marl-pg)"
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna
import pytest
import yaml
from optuna.trial import TrialState

import sb3_marl
from sb3_marl.experiments.core import distributed
from sb3_marl.experiments.core.runner import read_result, subprocess_env
from sb3_marl.experiments.table2.grid import build_table2_grid as build_grid
from sb3_marl.registry import ALGOS

ROOT = Path(__file__).resolve().parents[1]
#: Tiny runs: a few hundred agent-steps, a 2-episode final evaluation.
TINY = {"timesteps": 300, "eval_episodes": 2, "window": 10}


@pytest.fixture(scope="module")
def postgres_url() -> str:
    """:return: the test server's URL; skip loudly locally without one, fail in CI (``SB3_MARL_REQUIRE_POSTGRES``)"""
    url = os.environ.get("SB3_MARL_TEST_POSTGRES_URL")
    if url:
        return url
    if os.environ.get("SB3_MARL_REQUIRE_POSTGRES"):
        pytest.fail("SB3_MARL_TEST_POSTGRES_URL is unset although SB3_MARL_REQUIRE_POSTGRES is: PostgreSQL did not start")
    pytest.skip(
        "NOT RUN (not a pass): the PostgreSQL tests need SB3_MARL_TEST_POSTGRES_URL; start a server with "
        'eval "$(python sb3_marl/experiments/local_postgres.py start --dir /tmp/sb3-marl-pg)"'
    )


@pytest.fixture
def fresh_database(postgres_url: str) -> Iterator[str]:
    """:return: the URL of a new, empty database on the test server (dropped afterwards)"""
    import psycopg2

    base, _, _ = postgres_url.rpartition("/")
    name = f"fresh_{uuid.uuid4().hex[:12]}"
    conn = psycopg2.connect(postgres_url)
    conn.autocommit = True
    with conn.cursor() as cur:
        cur.execute(f"CREATE DATABASE {name}")
    yield f"{base}/{name}"
    with conn.cursor() as cur:
        cur.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
    conn.close()


def study_name() -> str:
    return f"grid_{uuid.uuid4().hex[:8]}"


def worker_cmd(storage: str, study: str, results: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "sb3_marl.experiments",
        "table2",
        "--storage",
        storage,
        "--study-name",
        study,
        "--worker",
        "--results",
        str(results),
        *extra,
    ]


def start(cmd: list[str], log: Path) -> subprocess.Popen[bytes]:
    """A worker in its own process group (so a SIGKILL can take its run with it), output to ``log``."""
    with log.open("wb") as out:
        return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=subprocess_env(), start_new_session=True)


def finish(proc: subprocess.Popen[bytes], log: Path, timeout: float = 240) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError(f"worker timed out:\n{log.read_text()[-3000:]}") from None


def tiny_grid(methods: list[str], scenarios: list[str], seeds: int) -> list[Any]:
    specs, missing = build_grid(methods, scenarios, range(seeds), registered=set(ALGOS), **TINY)
    assert not missing
    return specs


def test_d1_grid_runs_exactly_once_with_two_workers(postgres_url: str, tmp_path: Path) -> None:
    specs = tiny_grid(["vdn", "iql"], ["2v2", "3v2"], seeds=3)
    assert len(specs) == 12
    study = study_name()
    storage = distributed.make_storage(postgres_url)
    assert distributed.enqueue_grid(storage, study, specs) == (12, 0)
    assert distributed.enqueue_grid(storage, study, specs) == (0, 12)  # idempotent: nothing enqueued twice
    logs = [tmp_path / f"worker{i}.log" for i in range(2)]
    procs = [start(worker_cmd(postgres_url, study, tmp_path / "res"), log) for log in logs]
    codes = [finish(proc, log) for proc, log in zip(procs, logs, strict=True)]
    assert codes == [0, 0], "\n".join(log.read_text()[-2000:] for log in logs)

    trials = optuna.load_study(study_name=study, storage=storage).trials
    assert len(trials) == 12 and all(t.state == TrialState.COMPLETE for t in trials)
    key = lambda p: tuple(sorted(p.items()))  # noqa: E731
    assert sorted(key(t.params) for t in trials) == sorted(key(distributed.point_params(s)) for s in specs)
    ran_by = {t.user_attrs["worker"] for t in trials}
    assert len(ran_by) == 2, f"one worker ran everything: {ran_by}"
    for spec in specs:
        folder = distributed.run_dir(tmp_path / "res", spec)
        result = read_result(folder)
        assert result is not None, f"no result.json in {folder}"
        model = sb3_marl.load(folder / result["model_path"], device="cpu")
        assert model.num_timesteps >= TINY["timesteps"]


def _manifests(folder: Path) -> list[Path]:
    return sorted(folder.rglob("checkpoints/step_*/manifest.json"))


def test_d2_killed_worker_is_retried_and_resumes(postgres_url: str, tmp_path: Path) -> None:
    specs, _ = build_grid(["vdn"], ["2v2"], [0], registered=set(ALGOS), timesteps=30_000, eval_episodes=2, window=10)
    study = study_name()
    storage = distributed.make_storage(postgres_url, heartbeat_interval=1, grace_period=3, max_retry=1)
    distributed.enqueue_grid(storage, study, specs)
    flags = ["--heartbeat-interval", "1", "--grace-period", "3", "--max-retry", "1", "--save-freq", "3000"]
    folder = distributed.run_dir(tmp_path / "res", specs[0])
    log_a = tmp_path / "a.log"
    worker_a = start(worker_cmd(postgres_url, study, tmp_path / "res", *flags), log_a)
    deadline = time.time() + 120
    while not _manifests(folder):
        assert worker_a.poll() is None, f"worker A ended before its first checkpoint:\n{log_a.read_text()[-3000:]}"
        assert time.time() < deadline, f"no checkpoint within 120 s:\n{log_a.read_text()[-3000:]}"
        time.sleep(0.2)
    os.killpg(worker_a.pid, signal.SIGKILL)  # the worker and its run: a lost machine
    worker_a.wait()
    assert read_result(folder) is None
    time.sleep(5)  # past the grace period (3 s without heartbeat)

    log_b = tmp_path / "b.log"
    worker_b = start(worker_cmd(postgres_url, study, tmp_path / "res", *flags), log_b)
    assert finish(worker_b, log_b) == 0, log_b.read_text()[-3000:]
    trials = optuna.load_study(study_name=study, storage=storage).trials
    original = trials[0]
    assert original.state == TrialState.FAIL
    retries = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(retries) == 1
    retry = retries[0]
    assert retry.params == original.params
    assert retry.system_attrs["failed_trial"] == original.number
    result = read_result(folder)
    assert result is not None
    # run_one records the agent-steps its training resumed from (the checkpoint's num_timesteps)
    assert result.get("resumed_from", 0) > 0, f"the retry did not resume from the checkpoint: {result.get('resumed_from')}"
    assert retry.user_attrs["resumed_from"] == result["resumed_from"]


def _two_at_once(storage: str, results: Path, tmp_path: Path, *extra: str) -> None:
    study = study_name()
    logs = [tmp_path / f"{uuid.uuid4().hex[:6]}.log" for _ in range(2)]
    procs = [start(worker_cmd(storage, study, results, *extra), log) for log in logs]
    for proc, log in zip(procs, logs, strict=True):
        assert finish(proc, log, timeout=120) == 0, log.read_text()[-3000:]
        assert "no waiting trial left" in log.read_text()


def test_d3_concurrent_start_on_fresh_journal_and_postgres(fresh_database: str, tmp_path: Path) -> None:
    journal = tmp_path / "fresh" / "study.log"
    assert not journal.exists()
    _two_at_once(str(journal), tmp_path / "res", tmp_path)
    _two_at_once(fresh_database, tmp_path / "res", tmp_path)  # two processes creating the schema at once


def test_d3_sqlite_with_two_workers_is_refused(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    with pytest.raises(distributed.DistributedError, match=r"SQLite .* refused"):
        distributed.make_storage(url, workers=2)
    distributed.make_storage(url, workers=1)  # one worker is fine
    proc = subprocess.run(
        worker_cmd(url, "s", tmp_path / "res", "--workers", "2"), capture_output=True, text=True, env=subprocess_env()
    )
    assert proc.returncode == 2
    assert "SQLite" in proc.stderr and "refused" in proc.stderr and "postgresql://" in proc.stderr


def test_journal_stale_running_trial_is_failed_and_requeued(tmp_path: Path) -> None:
    storage = distributed.make_storage(str(tmp_path / "s.log"))
    specs = tiny_grid(["vdn"], ["2v2"], seeds=1)
    distributed.enqueue_grid(storage, "s", specs)
    study = optuna.load_study(study_name="s", storage=storage)
    claimed = study._pop_waiting_trial_id()  # a worker claims it, then dies
    assert claimed is not None
    assert distributed.fail_stale_running(study, older_than=3600) == []
    assert distributed.fail_stale_running(study, older_than=0) == [0]
    states = [t.state for t in study.trials]
    assert states == [TrialState.FAIL, TrialState.WAITING]
    assert study.trials[1].system_attrs["failed_trial"] == 0
    assert distributed.enqueue_grid(storage, "s", specs) == (0, 1)  # the re-queued copy counts as there


def test_train_optimize_journal_and_trial_id(tmp_path: Path) -> None:
    storage = str(tmp_path / "hpo.log")
    common = ["--algo", "maddpg", "--env", "DefenseAttack-2v2-v0", "-f", str(tmp_path / "logs")]
    common += ["-params", "n_envs:2", "learning_starts:64", "--storage", storage, "--study-name", "hpo"]
    optimize = [*common, "-optimize", "--n-trials", "2", "-n", "512", "--n-evaluations", "2", "--eval-episodes", "1"]
    optimize += ["--no-optim-plots", "--seed", "0"]
    env = subprocess_env()
    proc = subprocess.run([sys.executable, "train.py", *optimize], cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    trials = optuna.load_study(study_name="hpo", storage=distributed.make_storage(storage)).trials
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    assert all(t.intermediate_values for t in trials), "the trial evaluation never ran"

    train = [*common, "--trial-id", "0", "-n", "128", "--eval-freq", "-1", "--seed", "0"]
    proc = subprocess.run([sys.executable, "train.py", *train], cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (config,) = (tmp_path / "logs" / "maddpg").glob("DefenseAttack-2v2-v0_*/DefenseAttack-2v2-v0/config.yml")
    saved = yaml.safe_load(config.read_text())
    params = trials[0].params
    assert saved["learning_rate"] == pytest.approx(params["learning_rate"])
    assert saved["tau"] == pytest.approx(params["tau"])
    assert saved["batch_size"] == 2 ** params["batch_size_pow"]
    assert saved["learning_starts"] == 64  # -params still override the trial's values
