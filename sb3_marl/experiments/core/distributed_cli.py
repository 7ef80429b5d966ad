"""
The flags of a distributed grid and what they do: enqueue the grid on an Optuna study, or drain it with
``--workers`` processes (:mod:`~sb3_marl.experiments.core.distributed`); Ray Tune's flags beside them
(:mod:`~sb3_marl.experiments.core.ray_backend`). Optuna and Ray are imported only when used.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence

from sb3_marl.experiments.core.flags import add_save_freq
from sb3_marl.experiments.core.grid import Grid, RunSpec


def add_distributed_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the Optuna and the Ray Tune flag groups to a grid study's parser."""
    dist = parser.add_argument_group("distributed runs (Optuna)")
    dist.add_argument("--storage", default=None, help="a journal file (*.log), postgresql://... or sqlite:///... URL")
    dist.add_argument("--study-name", default=None, help="the Optuna study holding the grid")
    dist.add_argument("--worker", action="store_true", help="drain the study instead of enqueueing the grid")
    dist.add_argument("--workers", type=int, default=1, help="worker processes this command starts (with --worker)")
    add_save_freq(dist, "checkpoint every n agent-steps (resume after a kill)")
    dist.add_argument(
        "--fail-stale-older-than",
        type=float,
        default=None,
        metavar="SECONDS",
        help="journal files have no heartbeat: fail and re-queue RUNNING trials started longer ago than this",
    )
    dist.add_argument("--heartbeat-interval", type=int, default=60, help="seconds between heartbeats (RDB storages)")
    dist.add_argument("--grace-period", type=int, default=None, help="seconds without heartbeat before a retry")
    dist.add_argument("--max-retry", type=int, default=3, help="times a killed trial is queued again")
    ray = parser.add_argument_group("distributed runs (Ray Tune, the optional backend: pip install -e '.[ray]')")
    ray.add_argument("--ray", action="store_true", help="run the grid as Ray Tune trials (one CPU each)")
    ray.add_argument("--ray-address", default=None, help="an existing cluster (auto, host:port); default: a local one")
    ray.add_argument("--max-failures", type=int, default=3, help="restarts of a failed Ray trial (it resumes)")


def run_distributed(args: argparse.Namespace, specs: Sequence[RunSpec], grid: Grid) -> int:
    """
    Enqueue the grid, or (``--worker``) drain it with ``--workers`` processes.

    :param args: parsed flags with ``--storage``
    :param specs: the grid's runs
    :param grid: the study's grid
    :return: exit status (1 if a run failed in this command, 2 on a refused storage)
    """
    from sb3_marl.experiments.core import distributed
    from sb3_marl.experiments.core.distributed_worker import worker

    if not args.study_name:
        print("--storage needs --study-name (the same on every worker)", file=sys.stderr)
        return 2
    workers = max(1, args.workers) if args.worker else 1
    try:
        storage = distributed.make_storage(args.storage, workers, args.heartbeat_interval, args.grace_period, args.max_retry)
    except distributed.DistributedError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not args.worker:
        enqueued, skipped = distributed.enqueue_grid(storage, args.study_name, specs)
        print(f"study {args.study_name!r}: {enqueued} runs enqueued, {skipped} already there", flush=True)
        return 0
    if workers > 1:  # N plain worker processes of this same command
        argv = [*args.argv, "--workers", "1"]
        procs = [subprocess.Popen([sys.executable, "-m", "sb3_marl.experiments", *argv]) for _ in range(workers)]
        return max(proc.wait() for proc in procs)
    try:
        report = worker(
            storage,
            args.study_name,
            args.results,
            grid,
            save_freq=args.save_freq,
            fail_stale_older_than=args.fail_stale_older_than,
            max_retry=args.max_retry,
        )
    except KeyboardInterrupt:
        print("interrupted: the running trial is queued again", file=sys.stderr)
        return 130
    return 1 if report.failed else 0
