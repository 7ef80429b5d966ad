"""
What a run of a grid does around its training, shared by :mod:`sb3_marl.experiments.core.run_one` (one model) and
:mod:`sb3_marl.experiments.table3.run_teams` (two learning teams): its own flags beside ``train.py``'s, the run
folder, resuming from the folder's latest valid checkpoint, the paper's training-time evaluation, and ``result.json``
written last (atomically), so that a folder with ``result.json`` is a finished run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import set_random_seed

from sb3_marl.checkpoints import latest_valid_checkpoint
from sb3_marl.cli.args import check_names
from sb3_marl.cli.train import build_parser
from sb3_marl.experiments.core.grid import EVAL_SEED, TRAINING_WINDOW
from sb3_marl.experiments.core.metrics import TABLE_METRICS, last_window_summary, read_episode_metrics

#: Files of a run folder.
RESULT_FILE = "result.json"
EPISODES_FILE = "episode_metrics.csv"
TRAIN_FOLDER = "train"

#: Env copies of the deterministic evaluation.
EVAL_COPIES = 50


def build_own_parser() -> argparse.ArgumentParser:
    """:return: the parser of the flags a run adds to ``train.py``'s"""
    p = argparse.ArgumentParser(prog="run_one", add_help=False)
    p.add_argument("--out", type=Path, required=True, help="the run folder")
    p.add_argument("--paper-name", default="", help="the paper's name of the method (recorded in result.json)")
    p.add_argument("--config-label", default="", help="'paper' or 'tuned' (recorded in result.json)")
    p.add_argument("--scenario", default="", help="scenario (recorded in result.json)")
    p.add_argument("--eval-episodes", dest="final_eval_episodes", type=int, default=1000, help="deterministic episodes")
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED, help="base seed of the deterministic evaluation")
    p.add_argument("--window", type=int, default=TRAINING_WINDOW, help="training episodes of the paper's evaluation")
    p.add_argument("--launched-at", type=float, default=None, help="time.time() when the process was launched")
    p.add_argument(
        "--metrics",
        nargs="+",
        default=None,
        help="env metrics logged per training episode and summarized (default: the defense game's, Table 2)",
    )
    return p


def split_args(
    argv: Sequence[str], own_parser: argparse.ArgumentParser
) -> tuple[argparse.Namespace, list[str], argparse.ArgumentParser]:
    """
    :param argv: a run's flags and ``train.py``'s
    :param own_parser: the run's own flags (:func:`build_own_parser`, maybe with more)
    :return: the run's arguments, the rest (``train.py``'s flags) and ``train.py``'s parser
    """
    own, rest = own_parser.parse_known_args(list(argv))
    return own, rest, build_parser()


def train_args(parser: argparse.ArgumentParser, rest: Sequence[str], out: Path) -> argparse.Namespace:
    """:return: ``train.py``'s arguments, logging into ``<out>/train``"""
    args = parser.parse_args([*rest, "-f", str(out / TRAIN_FOLDER)])
    args.uuid_value = ""
    return args


def find_resumable_run(out: Path, algo: str) -> Path | None:
    """
    :param out: a run folder (``--out``)
    :param algo: the ``--algo`` name
    :return: the newest training folder (``<out>/train/<algo>/<env>_<N>``) holding a valid checkpoint, or None
    """
    root = Path(out) / TRAIN_FOLDER / algo
    if not root.is_dir():
        return None

    def run_id(path: Path) -> int:
        tail = path.name.rsplit("_", 1)[-1]
        return int(tail) if tail.isdigit() else -1

    for candidate in sorted((p for p in root.iterdir() if p.is_dir()), key=run_id, reverse=True):
        if latest_valid_checkpoint(candidate) is not None:
            return candidate
    return None


def begin(
    prog: str,
    banner: str,
    own: argparse.Namespace,
    args: argparse.Namespace,
    parser: argparse.ArgumentParser,
    algo: str,
    check_algo: bool = True,
) -> Path | None:
    """
    Check the names, seed everything, create the run folder and find a checkpoint to resume from.

    :param prog: the command's name in its progress lines
    :param banner: what is trained (``maddpg on DefenseAttack-2v2-v0``)
    :param own: the run's arguments
    :param args: ``train.py``'s arguments (``args.resume`` is set when the folder holds a valid checkpoint)
    :param parser: ``train.py``'s parser (for its errors)
    :param algo: the ``--algo`` folder of the training runs
    :param check_algo: check that ``args.algo`` is registered
    :return: the training folder to resume, or None
    """
    check_names(parser, args, check_algo=check_algo)
    if args.seed < 0:
        args.seed = int(np.random.randint(2**31 - 1))
    set_random_seed(args.seed)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    out: Path = own.out
    out.mkdir(parents=True, exist_ok=True)
    print(f"{prog}: {banner}, seed {args.seed}, into {out}", flush=True)
    resumable = find_resumable_run(out, algo)
    if resumable is not None:
        args.resume = str(resumable)
        print(f"{prog}: resuming {resumable} from its latest valid checkpoint", flush=True)
    return resumable


def launch_time(own: argparse.Namespace) -> float:
    """:return: when the run's process was launched (``--launched-at``), else now"""
    return time.time() if own.launched_at is None else own.launched_at


def training_eval(out: Path, window: int, keys: Sequence[str] | None = None) -> dict[str, Any]:
    """:return: the paper's evaluation of the run's training episodes (the last ``window`` of them)"""
    return last_window_summary(read_episode_metrics(out / EPISODES_FILE), window=window, keys=keys or TABLE_METRICS)


def timed(evaluate: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """:return: the evaluation's summary with its ``wall_time_s``"""
    start = time.time()
    summary = evaluate()
    summary["wall_time_s"] = round(time.time() - start, 3)
    return summary


def labels(own: argparse.Namespace, args: argparse.Namespace, algo: str) -> dict[str, Any]:
    """:return: the fields of ``result.json`` that say which grid point the run is"""
    return {
        "paper_name": own.paper_name or algo,
        "config": own.config_label,
        "scenario": own.scenario,
        "env_id": args.env,
        "seed": args.seed,
    }


def timings(start: float, train_start: float, train_time: float, steps: int, resumed_from: int) -> dict[str, Any]:
    """
    :param start: launch time
    :param train_start: when training started (after imports, env and model creation)
    :param train_time: seconds of training
    :param steps: agent-steps at the end
    :param resumed_from: agent-steps of the checkpoint the run resumed from (0: none)
    :return: the wall times and the training speed of ``result.json``
    """
    return {
        "setup_wall_time_s": round(train_start - start, 3),
        "train_wall_time_s": round(train_time, 3),
        "wall_time_s": round(time.time() - start, 3),  # from the launch (with --launched-at) to the end
        "agent_steps_per_s": round((steps - resumed_from) / max(train_time, 1e-9), 1),
        "resumed_from": int(resumed_from),
    }


def write_json(path: Path, data: dict[str, Any]) -> None:
    """
    Write JSON atomically (a temporary file renamed), so that a half-written file never exists.

    :param path: destination
    :param data: the content
    """
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def finish(prog: str, out: Path, result: dict[str, Any]) -> None:
    """Write ``<out>/result.json``: the run is finished."""
    write_json(out / RESULT_FILE, result)
    print(f"{prog}: wrote {out / RESULT_FILE}", flush=True)
