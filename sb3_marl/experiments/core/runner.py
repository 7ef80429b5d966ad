"""Run a grid: one subprocess per run (``python -m <spec.module>``), ``jobs`` at a time, skipping finished runs."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sb3_marl
from sb3_marl.experiments.core.grid import RunSpec
from sb3_marl.experiments.core.run_base import RESULT_FILE, find_resumable_run

#: Output of a run's subprocess, inside its folder.
LOG_FILE = "run.log"


def runs_folder(results: Path) -> Path:
    """:return: ``<results>/runs``"""
    return Path(results) / "runs"


def read_result(run_dir: Path) -> dict[str, Any] | None:
    """
    :param run_dir: a run folder
    :return: its ``result.json`` (None if missing or unreadable: the run is not finished)
    """
    path = run_dir / RESULT_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


@dataclass
class RunOutcome:
    """
    :param spec: the run
    :param status: ``"skipped"`` (finished before), ``"busy"`` (running in another process), ``"done"``, ``"failed"``
        or ``"cancelled"``
    :param seconds: wall time of the subprocess
    :param returncode: its exit status (None if not run)
    :param result: the run's ``result.json``
    """

    spec: RunSpec
    status: str
    seconds: float = 0.0
    returncode: int | None = None
    result: dict[str, Any] | None = None


def subprocess_env() -> dict[str, str]:
    """:return: the environment of a run: this package importable, one BLAS/OpenMP thread per run"""
    env = dict(os.environ)
    root = str(Path(sb3_marl.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    return env


class GridRunner:
    """
    :param results: the results folder (runs go to ``<results>/runs/<run name>/``)
    :param jobs: runs at once
    :param python: interpreter of the subprocesses
    :param echo: where progress lines go
    :param describe_run: the one-line account of a finished run (default: :func:`describe`, Table 2's MHR)
    :param extra_args: more flags for every run's subprocess (e.g. ``--save-freq N``)
    """

    def __init__(
        self,
        results: Path,
        jobs: int = 1,
        python: str = sys.executable,
        echo: Callable[[str], None] | None = None,
        describe_run: Callable[[RunOutcome, Path], str] | None = None,
        extra_args: Sequence[str] = (),
    ) -> None:
        self.results = Path(results)
        self.jobs = max(1, int(jobs))
        self.python = python
        self.echo = echo or (lambda line: print(line, flush=True))
        self.describe_run = describe_run or describe
        self.extra_args = list(extra_args)
        self._lock = threading.Lock()
        self._procs: dict[str, subprocess.Popen[bytes]] = {}
        self._stopping = False

    def run_dir(self, spec: RunSpec) -> Path:
        """:return: the folder of a run"""
        return runs_folder(self.results) / spec.name

    def command(self, spec: RunSpec) -> list[str]:
        """:return: the subprocess command of a run"""
        return [
            self.python,
            "-m",
            spec.module,
            *spec.argv(self.run_dir(spec)),
            *self.extra_args,
            "--launched-at",
            str(time.time()),
        ]

    def lock_path(self, spec: RunSpec) -> Path:
        """:return: the lock file of a run, beside its folder (a restart from scratch removes the folder)"""
        return runs_folder(self.results) / f".{spec.name}.lock"

    def _run(self, spec: RunSpec) -> RunOutcome:
        """
        Run ``spec`` holding an exclusive ``flock`` on its lock file, shared with the subprocess (``pass_fds``): so a
        second runner over the same grid (or a killed runner whose subprocess still trains) leaves the run alone
        instead of writing into the same folder. The kernel drops the lock when the last process holding it ends.
        """
        lock_path = self.lock_path(spec)
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        with lock_path.open("a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return RunOutcome(spec, "busy")
            return self._run_locked(spec, lock.fileno())

    def _run_locked(self, spec: RunSpec, lock_fd: int) -> RunOutcome:
        run_dir = self.run_dir(spec)
        finished = read_result(run_dir)
        if finished is not None:  # finished meanwhile by another process (a second runner, a run started by hand)
            return RunOutcome(spec, "skipped", result=finished)
        resumable = run_dir.exists() and find_resumable_run(run_dir, spec.row.algo) is not None
        if run_dir.exists() and not resumable:  # an interrupted run without checkpoint: start again from scratch
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)  # with a checkpoint, the run resumes it
        start = time.time()
        with (run_dir / LOG_FILE).open("ab" if resumable else "wb") as log:
            with self._lock:
                if self._stopping:
                    return RunOutcome(spec, "cancelled")
                proc = subprocess.Popen(
                    self.command(spec), stdout=log, stderr=subprocess.STDOUT, env=subprocess_env(), pass_fds=(lock_fd,)
                )
                self._procs[spec.name] = proc
            returncode = proc.wait()
        with self._lock:
            self._procs.pop(spec.name, None)
        result = read_result(run_dir)
        status = "done" if returncode == 0 and result is not None else "failed"
        return RunOutcome(spec, status, time.time() - start, returncode, result)

    def stop(self) -> None:
        """Terminate the running subprocesses and start no more."""
        with self._lock:
            self._stopping = True
            procs = list(self._procs.values())
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()

    def _line(self, done: int, total: int, running: int, text: str) -> str:
        return f"[{done:>{len(str(total))}}/{total} done | {running} running | {total - done - running} waiting] {text}"

    def run(self, specs: Sequence[RunSpec]) -> list[RunOutcome]:
        """
        Run every spec whose folder has no ``result.json``; print a progress line at each start and end.

        :param specs: the grid
        :return: one outcome per spec, in the grid's order
        :raises KeyboardInterrupt: after terminating the running subprocesses (their runs are re-run next time)
        """
        outcomes: dict[str, RunOutcome] = {}
        todo: list[RunSpec] = []
        for spec in specs:
            result = read_result(self.run_dir(spec))
            if result is not None:
                outcomes[spec.name] = RunOutcome(spec, "skipped", result=result)
            else:
                todo.append(spec)
        total = len(specs)
        done = len(outcomes)
        self.echo(f"{total} runs: {done} finished before (skipped), {len(todo)} to run, {self.jobs} at a time")
        if not todo:
            return [outcomes[spec.name] for spec in specs]
        queue = list(todo)
        running: dict[Future[RunOutcome], RunSpec] = {}
        with ThreadPoolExecutor(max_workers=self.jobs) as pool:
            try:
                while queue or running:
                    while queue and len(running) < self.jobs:
                        spec = queue.pop(0)
                        running[pool.submit(self._run, spec)] = spec
                        self.echo(self._line(done, total, len(running), f"start {spec.name}"))
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for future in finished:
                        running.pop(future)
                        outcome = future.result()
                        outcomes[outcome.spec.name] = outcome
                        done += 1
                        if outcome.status == "busy":
                            line = f"skipped {outcome.spec.name}: running in another process ({self.lock_path(outcome.spec)})"
                        elif outcome.status == "skipped":
                            line = f"skipped {outcome.spec.name}: finished meanwhile by another process"
                        else:
                            line = self.describe_run(outcome, self.run_dir(outcome.spec))
                        self.echo(self._line(done, total, len(running), line))
            except KeyboardInterrupt:
                self.echo("interrupted: stopping the running runs (next time they resume from a checkpoint, or restart)")
                self.stop()
                raise
        return [outcomes[spec.name] for spec in specs]


def training_mhr(result: dict[str, Any]) -> str:
    """:return: the defense game's account of a run: the MHR of its last training episodes"""
    training = result.get("training_eval", {})
    mhr = training.get("MHR")
    mhr_text = f"{100 * mhr:.1f}%" if isinstance(mhr, int | float) else "n/a"
    return f"last-{training.get('episodes_used', 0)} MHR {mhr_text}"


def describe(outcome: RunOutcome, run_dir: Path, detail: Callable[[dict[str, Any]], str] = training_mhr) -> str:
    """
    :param outcome: a finished run
    :param run_dir: its folder
    :param detail: what the line says of a run's ``result.json`` (default: :func:`training_mhr`)
    :return: a one-line account of the run
    """
    name = outcome.spec.name
    if outcome.status != "done" or outcome.result is None:
        return f"FAILED {name} (exit {outcome.returncode}; see {run_dir / LOG_FILE})"
    result = outcome.result
    return f"done {name} in {outcome.seconds:.0f} s ({result.get('agent_steps_per_s', 0):.0f} agent-steps/s; {detail(result)})"
