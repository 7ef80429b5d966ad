"""
``python -m sb3_marl.experiments.run_teams --out DIR [--paper-name ...] <train.py flags with --algo teams>``: one run
of the Table 3 grid (learned attackers against learned defenders).

As :mod:`sb3_marl.experiments.run_one` for a single model: trains as ``train.py --algo teams`` does, into
``DIR/train``, logs every training episode's metrics to ``DIR/episode_metrics.csv`` (the defenders' model counts the
steps: ``timesteps`` = defender agent-steps), then evaluates the pair of final zips deterministically on fixed seeds
and writes ``DIR/result.json`` last (atomically): a folder with ``result.json`` is a finished run.

Resuming, as ``run_one`` does: with ``--save-freq N`` (``train.py``'s flag, agent-steps of the shared env) the run
writes team checkpoints into its training folder; if the folder of an interrupted run holds a valid one, the next
``run_teams`` with the same flags resumes from it (``train.py --algo teams --resume`` semantics: same folder, both
models' counters, buffers and schedules over the original horizon) instead of starting over, records the
checkpoint's step as ``resumed_from`` in ``result.json``, and ``episode_metrics.csv`` continues from that step. Without
a checkpoint, an interrupted run starts again from scratch. Once ``result.json`` is written the checkpoints are
deleted (each holds both teams' full replay buffers, hundreds of MB; the final zips stay) unless
``--keep-checkpoints`` is given.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import set_random_seed

from sb3_marl.checkpoints import checkpoints_dir
from sb3_marl.cli.args import check_names
from sb3_marl.cli.train import build_parser
from sb3_marl.cli.train_teams import TEAMS_ALGO, run_teams
from sb3_marl.config import ConfigError
from sb3_marl.experiments.callbacks import EpisodeMetricsLogger
from sb3_marl.experiments.metrics import TABLE_METRICS, last_window_summary, read_episode_metrics
from sb3_marl.experiments.run_one import (
    EPISODES_FILE,
    EVAL_COPIES,
    RESULT_FILE,
    TRAIN_FOLDER,
    build_own_parser,
    find_resumable_run,
    write_json,
)
from sb3_marl.team_evaluation import evaluate_pairing


def evaluate_team_final(
    env_id: str,
    zips: dict[str, Any],
    episodes: int,
    seed: int,
    deterministic_action: str | None = None,
) -> dict[str, Any]:
    """
    The final deterministic evaluation of a team run: its attackers against its defenders on fixed seeds.

    :param env_id: the run's env id
    :param zips: team -> zip path
    :param episodes: copy episodes
    :param seed: env copy k is seeded ``seed + k``
    :param deterministic_action: every MADDPG zip acts with it (``None``: each zip's own)
    :return: ``episodes``, ``seed``, ``mean_return``, the table metrics, ``MAR_defenders`` / ``MAR_attackers``,
        ``deterministic_action`` (team -> action), ``deterministic`` and ``seeding``
    """
    played = evaluate_pairing(
        env_id,
        zips["attacker"],
        zips["defender"],
        n_episodes=episodes,
        n_envs=max(1, min(EVAL_COPIES, episodes)),
        seed=seed,
        deterministic_action=deterministic_action,
    )
    keys = ("episodes", "seed", "mean_return", *TABLE_METRICS, "MAR_defenders", "MAR_attackers", "deterministic_action")
    final = {key: played.get(key) for key in keys}
    final.update(deterministic=True, seeding=f"env copy k seeded {seed} + k")
    return final


def parse(argv: Sequence[str]) -> tuple[argparse.Namespace, argparse.Namespace, argparse.ArgumentParser]:
    """
    :param argv: this command's flags and ``train.py``'s (``--algo teams``)
    :return: this command's arguments, ``train.py``'s arguments and ``train.py``'s parser
    """
    own_parser = build_own_parser()
    own_parser.add_argument(
        "--keep-checkpoints", action="store_true", help="keep the training checkpoints after result.json is written"
    )
    own, rest = own_parser.parse_known_args(list(argv))
    parser = build_parser()
    args = parser.parse_args([*rest, "-f", str(own.out / TRAIN_FOLDER)])
    if args.algo != TEAMS_ALGO:
        parser.error(f"run_teams trains --algo {TEAMS_ALGO}, got --algo {args.algo}")
    args.uuid_value = ""
    return own, args, parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Train both teams, evaluate the pair both ways, write ``result.json``; exit 1 on a config error.

    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    own, args, parser = parse(sys.argv[1:] if argv is None else argv)
    start = time.time() if own.launched_at is None else own.launched_at
    check_names(parser, args, check_algo=False)
    if args.seed < 0:
        args.seed = int(np.random.randint(2**31 - 1))
    set_random_seed(args.seed)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    out: Path = own.out
    out.mkdir(parents=True, exist_ok=True)
    print(f"run_teams: {args.env}, seed {args.seed}, into {out}", flush=True)
    resumable = find_resumable_run(out, TEAMS_ALGO)
    if resumable is not None:
        args.resume = str(resumable)
        print(f"run_teams: resuming {resumable} from its latest valid checkpoint", flush=True)
    logger = EpisodeMetricsLogger(out / EPISODES_FILE, resume=resumable is not None)
    train_start = time.time()
    try:
        run = run_teams(args, callbacks={"defender": logger}, save_path=out / TRAIN_FOLDER / TEAMS_ALGO / args.env)
    except ConfigError as err:
        print(f"run_teams: config error: {err}", file=sys.stderr)
        sys.exit(1)
    train_time = time.time() - train_start
    models = run.trainer.models
    shared_steps = run.trainer.stepper.n_steps * run.trainer.env.num_envs
    if shared_steps < run.n_timesteps:  # interrupted (train.py's run_teams saves the zips and returns)
        print(f"run_teams: interrupted at {shared_steps}/{run.n_timesteps} agent-steps", file=sys.stderr)
        sys.exit(130)
    training = last_window_summary(read_episode_metrics(out / EPISODES_FILE), window=own.window)
    eval_start = time.time()
    final = evaluate_team_final(args.env, run.zips, own.final_eval_episodes, own.eval_seed)
    final["wall_time_s"] = round(time.time() - eval_start, 3)
    result: dict[str, Any] = {
        "algo": TEAMS_ALGO,
        "team_algos": dict(run.config.algos),
        "paper_name": own.paper_name or TEAMS_ALGO,
        "config": own.config_label,
        "scenario": own.scenario,
        "env_id": args.env,
        "seed": args.seed,
        "timesteps": int(shared_steps),
        "requested_timesteps": int(run.n_timesteps),
        "team_timesteps": {team: int(model.num_timesteps) for team, model in models.items()},
        "hyperparams": dict(args.hyperparams or {}),
        "env_kwargs": dict(run.config.env_kwargs),
        "n_envs": int(run.config.n_envs),
        "n_agents": int(run.trainer.env.layout.n_agents),
        "setup_wall_time_s": round(train_start - start, 3),
        "train_wall_time_s": round(train_time, 3),
        "wall_time_s": round(time.time() - start, 3),
        "agent_steps_per_s": round((shared_steps - run.resumed_from) / max(train_time, 1e-9), 1),
        "resumed_from": int(run.resumed_from),
        "model_paths": {team: os.path.relpath(path, out) for team, path in run.zips.items()},
        "config_yml": run.config.saved,
        "init_actor_from": dict(run.config.init_actor_from),  # team -> the zip its actor started from
        "init_critic": sorted(run.config.init_critic),  # teams whose critic started from that zip too
        "training_eval": training,
        "final_eval": final,
    }
    write_json(out / RESULT_FILE, result)
    print(f"run_teams: wrote {out / RESULT_FILE}", flush=True)
    if not own.keep_checkpoints and checkpoints_dir(run.save_path).is_dir():
        shutil.rmtree(checkpoints_dir(run.save_path))  # the run is finished: nothing to resume


if __name__ == "__main__":
    main()
