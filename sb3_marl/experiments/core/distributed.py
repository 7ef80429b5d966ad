"""
Grids on Optuna: enqueue every grid point once, then any number of worker processes, on any machines sharing
the results folder, drain the study.

- Storage (:func:`make_storage`): a path ending in ``.log`` is a ``JournalStorage`` file (one machine, the default:
  file locks, no server); ``postgresql://`` (or ``mysql://``) is an ``RDBStorage`` with heartbeats, so a trial whose
  worker died (``kill -9``, a lost machine) is failed after ``grace_period`` seconds and queued again with the same
  params (``RetryHeartbeatStaleTrialCallback``); ``sqlite://`` is accepted for one worker only (SQLite has no row
  locks for claiming enqueued trials, and two processes creating its schema at once race).
- A grid point (:func:`point_params`) is the trial's params: method, scenario, seed, budget. Its run folder is
  ``<results>/runs/<name>-<hash of the params>``, so a retried trial finds the killed one's folder, and the run
  resumes there from the latest valid checkpoint. The workers (:mod:`~sb3_marl.experiments.core.distributed_worker`)
  drain the study.
- ``JournalStorage`` has no heartbeat: ``--fail-stale-older-than SECONDS`` makes a worker fail (and queue again)
  the RUNNING trials that started longer ago than that. Pick a value above the longest run.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import time
import warnings
from collections.abc import Iterable, Mapping
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages.journal import JournalFileBackend
from optuna.trial import FrozenTrial, TrialState

from sb3_marl.experiments.core.grid import Grid, RunSpec
from sb3_marl.experiments.core.runner import runs_folder

#: Trial params of a grid point (all plain values, so they are Optuna categorical params).
POINT_KEYS: tuple[str, ...] = ("method", "scenario", "seed", "timesteps", "eval_episodes", "window")

#: The metric reported to Optuna: ``result.json``'s final deterministic evaluation; the attackers' hit rate, so
#: lower is better (the study minimizes it).
METRIC = "MHR"

#: Trial states that make a grid point "already there" for :func:`enqueue_grid` (FAIL and PRUNED are re-queued).
PRESENT_STATES = (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)

SQLITE_MESSAGE = (
    "SQLite storage ({url}) with {workers} workers is refused: SQLite has no row locks, so two workers can claim "
    "the same enqueued trial, and workers starting at once race to create its schema ('table ... already exists'). "
    "Use a journal file (--storage results/study.log) on one machine or PostgreSQL "
    "(--storage postgresql://user:password@host/db) for several; SQLite is fine with one worker."
)


class DistributedError(ValueError):
    """A storage or study that cannot be used as asked (the message says what to do)."""


def make_storage(
    url: str,
    workers: int = 1,
    heartbeat_interval: int = 60,
    grace_period: int | None = None,
    max_retry: int | None = 3,
) -> BaseStorage:
    """
    :param url: a ``.log`` path (JournalStorage), ``postgresql://...``, ``mysql://...`` or ``sqlite:///...``
    :param workers: worker processes this command will run against the storage (SQLite allows one)
    :param heartbeat_interval: seconds between a running trial's heartbeats (RDB storages)
    :param grace_period: seconds without a heartbeat after which a running trial is stale (None: Optuna's
        default, twice the interval)
    :param max_retry: how many times a stale trial is queued again (None: without limit)
    :return: the storage
    :raises DistributedError: on SQLite with more than one worker, or an unknown URL scheme
    """
    if url.endswith(".log"):
        path = Path(url.removeprefix("journal://"))
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    scheme = url.split(":", 1)[0].split("+", 1)[0]
    if scheme == "sqlite" and workers > 1:
        raise DistributedError(SQLITE_MESSAGE.format(url=url, workers=workers))
    if scheme not in ("sqlite", "postgresql", "postgres", "mysql"):
        raise DistributedError(
            f"--storage {url!r}: expected a journal file path ending in .log, postgresql://..., mysql://... or sqlite:///..."
        )
    if url.startswith(("postgres://", "postgresql://")):
        url = _postgres_driver(url)
    return _rdb_storage(url, heartbeat_interval, grace_period, max_retry)


def _postgres_driver(url: str) -> str:
    """
    :param url: ``postgresql://...`` (or ``postgres://``) without a driver
    :return: the URL naming the installed driver: SQLAlchemy 2.1 defaults to psycopg 3, while the ``distributed``
        extra installs psycopg2 (``postgresql+psycopg2://``)
    """
    rest = url.split("://", 1)[1]
    for module, driver in (("psycopg2", "psycopg2"), ("psycopg", "psycopg")):
        if importlib.util.find_spec(module) is not None:
            return f"postgresql+{driver}://{rest}"
    raise DistributedError(
        f"no PostgreSQL driver for {url.split('@')[-1]}: pip install 'sb3-marl[distributed]' (psycopg2-binary)"
    )


def _rdb_storage(url: str, heartbeat_interval: int, grace_period: int | None, max_retry: int | None) -> RDBStorage:
    """An RDBStorage; creating a fresh schema is retried, since two processes doing it at once can collide."""
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return RDBStorage(
                    url,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=grace_period,
                    heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=max_retry),
                )
        except Exception as err:  # sqlalchemy's IntegrityError / ProgrammingError on a concurrent CREATE TABLE
            if attempt == 4 or ("already exists" not in str(err) and "duplicate key" not in str(err)):
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def open_study(storage: BaseStorage, study_name: str) -> optuna.Study:
    """:return: the study, created if missing (concurrent creators get the same one); it minimizes :data:`METRIC`"""
    return optuna.create_study(storage=storage, study_name=study_name, load_if_exists=True, direction="minimize")


def point_params(spec: RunSpec) -> dict[str, Any]:
    """:return: the trial params of a grid run (``timesteps`` -1 when the zoo config's budget is used)"""
    return {
        "method": spec.row.name,
        "scenario": spec.scenario,
        "seed": int(spec.seed),
        "timesteps": -1 if spec.timesteps is None else int(spec.timesteps),
        "eval_episodes": int(spec.eval_episodes),
        "window": int(spec.window),
    }


def spec_of(params: Mapping[str, Any], grid: Grid) -> RunSpec:
    """
    :param params: trial params written by :func:`point_params`
    :param grid: the study's grid
    :return: the grid run
    :raises DistributedError: when the params are not a point of the grid
    """
    missing = [key for key in POINT_KEYS if key not in params]
    if missing or params["method"] not in grid.rows:
        raise DistributedError(f"trial params {dict(params)} are not a grid point (missing {missing} or unknown method)")
    timesteps = int(params["timesteps"])
    return grid.spec(
        grid.rows[str(params["method"])],
        str(params["scenario"]),
        int(params["seed"]),
        None if timesteps < 0 else timesteps,
        int(params["eval_episodes"]),
        int(params["window"]),
    )


def point_key(params: Mapping[str, Any]) -> str:
    """:return: a short hash of a grid point's params (the suffix of its run folder)"""
    return hashlib.sha256(json.dumps(dict(params), sort_keys=True).encode()).hexdigest()[:10]


def run_dir(results: Path, spec: RunSpec) -> Path:
    """:return: the run folder of a grid point: ``<results>/runs/<name>-<hash of its params>``"""
    return runs_folder(results) / f"{spec.name}-{point_key(point_params(spec))}"


def trial_point(trial: FrozenTrial) -> dict[str, Any]:
    """:return: the grid point of a trial (its params, or the enqueued values it has not recorded yet)"""
    fixed = trial.system_attrs.get("fixed_params")
    return dict(fixed) if isinstance(fixed, dict) and fixed else dict(trial.params)


def record_point(trial: optuna.Trial, params: Mapping[str, Any], grid: Grid) -> None:
    """
    Record a grid point as the trial's params (the enqueued values are fixed, so nothing is sampled). The
    distributions are the same for every trial of a study (Optuna requires it): all methods, all scenarios,
    integers.

    :param trial: a trial claimed from the queue
    :param params: its grid point
    :param grid: the study's grid
    """
    trial.suggest_categorical("method", list(grid.rows))
    trial.suggest_categorical("scenario", list(grid.scenarios))
    for key in POINT_KEYS[2:]:
        trial.suggest_int(key, -1, 2**62)
    unknown = set(params) - set(POINT_KEYS)
    if unknown:
        raise DistributedError(f"trial {trial.number}: unknown grid point keys {sorted(unknown)}")


def enqueue_grid(storage: BaseStorage, study_name: str, specs: Iterable[RunSpec]) -> tuple[int, int]:
    """
    Create the study (once: an existing study is reused) and enqueue each grid point not already waiting,
    running or complete, so that calling it twice enqueues nothing the second time.

    :param storage: the storage
    :param study_name: the study
    :param specs: the grid
    :return: (points enqueued now, points skipped because they are there already)
    """
    study = open_study(storage, study_name)
    study.set_user_attr("metric", f"final_eval.{METRIC} of result.json")
    present = {point_key(trial_point(trial)) for trial in study.get_trials(deepcopy=False, states=PRESENT_STATES)}
    enqueued = skipped = 0
    for spec in specs:
        params = point_params(spec)
        key = point_key(params)
        if key in present:
            skipped += 1
            continue
        study.enqueue_trial(params)
        present.add(key)
        enqueued += 1
    return enqueued, skipped


def fail_stale_running(study: optuna.Study, older_than: float, max_retry: int | None = 3) -> list[int]:
    """
    Fail the RUNNING trials that started more than ``older_than`` seconds ago and queue them again with the same
    params (what RDB heartbeats do, for a JournalStorage, which has none).

    :param study: the study
    :param older_than: seconds
    :param max_retry: how many times a trial is queued again
    :return: the numbers of the failed trials
    """
    limit = datetime.now() - timedelta(seconds=older_than)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retry = RetryHeartbeatStaleTrialCallback(max_retry=max_retry)
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if trial.datetime_start is None or trial.datetime_start > limit:
            continue
        try:
            if not study._storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL):
                continue
        except optuna.exceptions.UpdateFinishedTrialError:
            continue  # another worker failed it first
        failed.append(trial.number)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            retry(study, study._storage.get_trial(trial._trial_id))
    return failed


def metric_of(result: Mapping[str, Any]) -> float:
    """:return: the value reported to Optuna: the final evaluation's MHR (its mean return if the env has none)"""
    final = result.get("final_eval") or {}
    value = final.get(METRIC)
    if not isinstance(value, int | float):
        value = final.get("mean_return", 0.0)
    return float(value)
