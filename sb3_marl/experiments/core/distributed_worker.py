"""
The worker of a distributed grid (:mod:`sb3_marl.experiments.core.distributed`): claim an enqueued trial, run its
grid point in its run folder (resuming from the folder's latest valid checkpoint) while a thread records the trial's
heartbeat, report the final evaluation to Optuna; until no trial is waiting.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import optuna
from optuna.storages import BaseStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from sb3_marl.experiments.core.distributed import (
    METRIC,
    fail_stale_running,
    metric_of,
    open_study,
    record_point,
    run_dir,
    spec_of,
    trial_point,
)
from sb3_marl.experiments.core.grid import Grid, RunSpec
from sb3_marl.experiments.core.runner import LOG_FILE, read_result, subprocess_env


class Heartbeat:
    """
    A thread that records the trial's heartbeat every ``interval`` seconds while the run goes on (a no-op for
    storages without heartbeat).

    :param storage: the storage
    :param trial_id: the trial's storage id
    """

    def __init__(self, storage: BaseStorage, trial_id: int) -> None:
        interval = storage.get_heartbeat_interval() if isinstance(storage, RDBStorage) else None
        self.interval = interval
        self.storage = storage
        self.trial_id = trial_id
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        assert isinstance(self.storage, RDBStorage) and self.interval is not None
        while True:
            self.storage.record_heartbeat(self.trial_id)
            if self._stop.wait(self.interval):
                return

    def __enter__(self) -> Heartbeat:
        if self.interval is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()


def _libc() -> Any:
    try:
        return ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        return None


_LIBC = _libc() if sys.platform.startswith("linux") else None


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the run is killed when its worker dies, so a retried trial never shares its folder with an orphan."""
    if _LIBC is not None:
        _LIBC.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


@dataclass
class WorkerReport:
    """
    :param completed: trial numbers this worker completed
    :param failed: trial numbers whose run failed here
    :param stale: trial numbers this worker failed as stale (``--fail-stale-older-than``)
    """

    completed: list[int]
    failed: list[int]
    stale: list[int]


def worker_name() -> str:
    """:return: ``<host>:<pid>``, recorded on each trial the worker runs"""
    return f"{socket.gethostname()}:{os.getpid()}"


def worker(
    storage: BaseStorage,
    study_name: str,
    results: Path,
    grid: Grid,
    save_freq: int = -1,
    fail_stale_older_than: float | None = None,
    max_retry: int | None = 3,
    python: str = sys.executable,
    echo: Callable[[str], None] | None = None,
) -> WorkerReport:
    """
    Claim enqueued trials one at a time and run each (its spec's subprocess in its run folder, which resumes from
    the folder's latest valid checkpoint), reporting the final evaluation's MHR; stop when no trial is waiting.

    :param storage: the storage
    :param study_name: the study
    :param results: the results folder shared by all workers
    :param grid: the study's grid (what the trials' params are points of)
    :param save_freq: checkpoint every this many agent-steps (``--save-freq`` of the run; negative: never)
    :param fail_stale_older_than: seconds (storages without heartbeat): fail and re-queue older RUNNING trials
    :param max_retry: how many times such a trial is queued again
    :param python: interpreter of the runs
    :param echo: where progress lines go
    :return: what this worker did
    """
    say = echo or (lambda line: print(line, flush=True))
    study = open_study(storage, study_name)
    report = WorkerReport([], [], [])
    me = worker_name()
    while True:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # heartbeat storages: FAIL + retry callback
        if fail_stale_older_than is not None:
            report.stale += fail_stale_running(study, fail_stale_older_than, max_retry)
        # study.ask() would create a new trial when the queue is empty; a grid must only run enqueued points.
        trial_id = study._pop_waiting_trial_id()
        if trial_id is None:
            break
        trial = optuna.Trial(study, trial_id)
        frozen = storage.get_trial(trial_id)
        params = trial_point(frozen)
        record_point(trial, params, grid)
        spec = spec_of(params, grid)
        folder = run_dir(results, spec)
        trial.set_user_attr("worker", me)
        trial.set_user_attr("run_dir", os.path.relpath(folder, results))
        retried_from = frozen.system_attrs.get("failed_trial")
        say(
            f"{me}: trial {trial.number} {spec.name} -> {folder}"
            + (f" (retry of {retried_from})" if retried_from is not None else "")
        )
        returncode = _run(spec, folder, save_freq, python, storage, trial_id, study, trial, max_retry)
        result = read_result(folder)
        if returncode == 0 and result is not None:
            trial.set_user_attr("timesteps", result.get("timesteps"))
            if "resumed_from" in result:
                trial.set_user_attr("resumed_from", result["resumed_from"])
            study.tell(trial, metric_of(result))
            report.completed.append(trial.number)
            say(f"{me}: trial {trial.number} {spec.name} complete ({METRIC} {metric_of(result):.3f})")
        else:
            trial.set_user_attr("returncode", returncode)
            study.tell(trial, state=TrialState.FAIL)
            report.failed.append(trial.number)
            say(f"{me}: trial {trial.number} {spec.name} FAILED (exit {returncode}; see {folder / LOG_FILE})")
    say(f"{me}: no waiting trial left: {len(report.completed)} completed, {len(report.failed)} failed here")
    return report


def _run(
    spec: RunSpec,
    folder: Path,
    save_freq: int,
    python: str,
    storage: BaseStorage,
    trial_id: int,
    study: optuna.Study,
    trial: optuna.Trial,
    max_retry: int | None,
) -> int:
    """Run one grid point (skipped when its ``result.json`` exists: the worker died after the run ended)."""
    if read_result(folder) is not None:
        return 0
    folder.mkdir(parents=True, exist_ok=True)
    command = [python, "-m", spec.module, *spec.argv(folder), "--launched-at", str(time.time())]
    if save_freq > 0:
        command += ["--save-freq", str(save_freq)]
    with (folder / LOG_FILE).open("ab") as log:
        # started before the heartbeat thread: preexec_fn is only safe while this process has one thread
        proc = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, env=subprocess_env(), preexec_fn=_die_with_parent
        )
        try:
            with Heartbeat(storage, trial_id):
                return proc.wait()
        except KeyboardInterrupt:
            proc.terminate()
            proc.wait()
            study.tell(trial, state=TrialState.FAIL)  # queue it again now rather than after it goes stale
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                RetryHeartbeatStaleTrialCallback(max_retry=max_retry)(study, storage.get_trial(trial_id))
            raise
