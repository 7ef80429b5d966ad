"""
``python -m sb3_marl.experiments.table3.run_teams --out DIR [--paper-name ...] <train.py flags with --algo teams>``:
one run of the Table 3 grid (learned attackers against learned defenders).

As :mod:`sb3_marl.experiments.core.run_one` for a single model: trains as ``train.py --algo teams`` does, into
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

from sb3_marl.checkpoints import checkpoints_dir
from sb3_marl.cli.train_teams import TEAMS_ALGO, run_teams
from sb3_marl.config import ConfigError
from sb3_marl.experiments.core import run_base
from sb3_marl.experiments.core.callbacks import EpisodeMetricsLogger
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.run_base import EPISODES_FILE, EVAL_COPIES, TRAIN_FOLDER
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
    own_parser = run_base.build_own_parser()
    own_parser.add_argument(
        "--keep-checkpoints", action="store_true", help="keep the training checkpoints after result.json is written"
    )
    own, rest, parser = run_base.split_args(argv, own_parser)
    args = run_base.train_args(parser, rest, own.out)
    if args.algo != TEAMS_ALGO:
        parser.error(f"run_teams trains --algo {TEAMS_ALGO}, got --algo {args.algo}")
    return own, args, parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Train both teams, evaluate the pair both ways, write ``result.json``; exit 1 on a config error.

    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    own, args, parser = parse(sys.argv[1:] if argv is None else argv)
    start = run_base.launch_time(own)
    out: Path = own.out
    resumable = run_base.begin("run_teams", args.env, own, args, parser, TEAMS_ALGO, check_algo=False)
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
    training = run_base.training_eval(out, own.window)
    final = run_base.timed(lambda: evaluate_team_final(args.env, run.zips, own.final_eval_episodes, own.eval_seed))
    result: dict[str, Any] = {
        "algo": TEAMS_ALGO,
        "team_algos": dict(run.config.algos),
        **run_base.labels(own, args, TEAMS_ALGO),
        "timesteps": int(shared_steps),
        "requested_timesteps": int(run.n_timesteps),
        "team_timesteps": {team: int(model.num_timesteps) for team, model in models.items()},
        "hyperparams": dict(args.hyperparams or {}),
        "env_kwargs": dict(run.config.env_kwargs),
        "n_envs": int(run.config.n_envs),
        "n_agents": int(run.trainer.env.layout.n_agents),
        **run_base.timings(start, train_start, train_time, int(shared_steps), int(run.resumed_from)),
        "model_paths": {team: os.path.relpath(path, out) for team, path in run.zips.items()},
        "config_yml": run.config.saved,
        "init_actor_from": dict(run.config.init_actor_from),  # team -> the zip its actor started from
        "init_critic": sorted(run.config.init_critic),  # teams whose critic started from that zip too
        "training_eval": training,
        "final_eval": final,
    }
    run_base.finish("run_teams", out, result)
    if not own.keep_checkpoints and checkpoints_dir(run.save_path).is_dir():
        shutil.rmtree(checkpoints_dir(run.save_path))  # the run is finished: nothing to resume


if __name__ == "__main__":
    main()
