"""
Ray Tune as an optional backend for the grids (``pip install -e ".[ray]"``).

The trainable is the one the Optuna workers run (:mod:`sb3_marl.experiments.core.distributed_worker`): one grid
point = one subprocess of its spec's module in ``<results>/runs/<name>-<hash of its params>``, which resumes from
the folder's latest valid checkpoint. So when Ray restarts a failed trial (``FailureConfig(max_failures)``: the
process died, or its node was lost), the retry continues from the checkpoint on the shared results folder; Ray's own
checkpoints are not needed. Each trial reserves one CPU.

Security: a Ray cluster runs any code sent to its ports, which Ray binds on all interfaces. Start local clusters with
``--node-ip-address=127.0.0.1`` behind a firewall, and enable token auth (``RAY_AUTH_MODE=token``, Ray >= 2.52) on
shared networks. This module starts a local Ray only when no ``address`` is given, without dashboard or usage stats.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_marl.checkpoints import latest_valid_checkpoint
from sb3_marl.experiments.core.distributed import metric_of, point_params, run_dir, spec_of
from sb3_marl.experiments.core.grid import Grid, RunSpec
from sb3_marl.experiments.core.runner import LOG_FILE, read_result, subprocess_env

#: Environment variable a test sets to make the first attempt of every trial die right after its first checkpoint
#: (a stand-in for a lost node); the retry must then resume.
FAIL_ONCE_ENV = "SB3_MARL_RAY_FAIL_ONCE_AFTER_CHECKPOINT"


class RayBackendError(RuntimeError):
    """Ray is missing, or a trial of the grid failed after all its retries."""


def _import_ray() -> Any:
    try:
        import ray
        from ray import tune
    except ImportError as err:  # pragma: no cover - depends on the extra
        raise RayBackendError("the Ray backend needs Ray Tune: pip install -e '.[ray]'") from err
    return ray, tune


def _has_checkpoint(folder: Path) -> bool:
    train = folder / "train"
    return train.is_dir() and any(latest_valid_checkpoint(run) is not None for run in train.glob("*/*") if run.is_dir())


def run_point(config: dict[str, Any], grid: Grid) -> None:
    """
    The Ray trainable: run one grid point (resuming from its checkpoint) and report the final evaluation
    (``metric``: the MHR, or the mean return; ``timesteps``, ``resumed_from``, ``node``, ``run_dir``).

    :param config: ``point`` (grid-point params), ``results`` (shared results folder), ``save_freq`` (agent-steps)
    :param grid: the study's grid (``tune.with_parameters``)
    """
    import ray
    from ray import tune

    spec = spec_of(config["point"], grid)
    folder = run_dir(Path(config["results"]), spec)
    folder.mkdir(parents=True, exist_ok=True)
    if read_result(folder) is None:
        command = [sys.executable, "-m", spec.module, *spec.argv(folder)]
        if int(config["save_freq"]) > 0:
            command += ["--save-freq", str(int(config["save_freq"]))]
        marker = folder / ".ray_failed_once"
        fail_once = os.environ.get(FAIL_ONCE_ENV) == "1" and not marker.exists()
        with (folder / LOG_FILE).open("ab") as log:
            proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=subprocess_env())
            while proc.poll() is None:
                if fail_once and _has_checkpoint(folder):
                    proc.kill()
                    proc.wait()
                    marker.touch()
                    raise RuntimeError(f"{FAIL_ONCE_ENV}: trial of {spec.name} killed after its first checkpoint")
                time.sleep(0.2)
        if proc.returncode != 0:
            raise RuntimeError(f"{spec.module} for {spec.name} exited {proc.returncode}; see {folder / LOG_FILE}")
    result = read_result(folder)
    if result is None:
        raise RuntimeError(f"{spec.module} for {spec.name} wrote no result.json in {folder}")
    tune.report(
        {
            "metric": metric_of(result),
            "timesteps": int(result.get("timesteps", 0)),
            "resumed_from": int(result.get("resumed_from", 0)),
            "node": ray.get_runtime_context().get_node_id(),
            "run_dir": str(folder),
        }
    )


def run_grid(
    specs: Sequence[RunSpec],
    results: Path,
    grid: Grid,
    *,
    save_freq: int = -1,
    max_failures: int = 3,
    address: str | None = None,
    num_cpus: int | None = None,
    storage_path: Path | None = None,
) -> list[dict[str, Any]]:
    """
    Run every grid point as a Ray Tune trial.

    :param specs: the grid's runs
    :param results: the results folder (shared by all nodes)
    :param grid: the study's grid (what the trials' params are points of)
    :param save_freq: checkpoint every this many agent-steps, so that a restarted trial resumes
    :param max_failures: restarts of a failed trial (Ray's ``FailureConfig``)
    :param address: an existing cluster (``auto`` or ``host:port``); ``None`` starts a local one on 127.0.0.1
    :param num_cpus: CPUs of the local cluster (default: all)
    :param storage_path: where Ray keeps its experiment state (default ``<results>/ray``)
    :return: the reported metrics of every trial
    :raises RayBackendError: if a trial failed after all its restarts
    """
    ray, tune = _import_ray()
    results = Path(results).resolve()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, _node_ip_address="127.0.0.1")
        else:
            ray.init(address=address)
    try:
        tuner = tune.Tuner(
            tune.with_resources(tune.with_parameters(run_point, grid=grid), {"cpu": 1}),
            param_space={
                "point": tune.grid_search([point_params(spec) for spec in specs]),
                "results": str(results),
                "save_freq": save_freq,
            },
            run_config=tune.RunConfig(
                storage_path=str((storage_path or results / "ray").resolve()),
                failure_config=tune.FailureConfig(max_failures=max_failures),
                verbose=0,
            ),
        )
        outcomes = tuner.fit()
        errors = [str(r.error) for r in outcomes if r.error is not None]
        if errors:
            raise RayBackendError(f"{len(errors)} trial(s) failed after {max_failures} restarts: {errors[:3]}")
        return [dict(r.metrics) for r in outcomes]
    finally:
        if started_here:
            ray.shutdown()
