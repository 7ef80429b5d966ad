"""
``python -m sb3_marl.experiments.core.run_one --out DIR [--paper-name ...] <train.py flags>``: one run of a grid.

Trains as ``train.py`` does (same parser, same :class:`~sb3_marl.cli.experiment_manager.MultiAgentExperimentManager`),
with an :class:`~sb3_marl.experiments.core.callbacks.EpisodeMetricsLogger` appended to the manager's callbacks, then
evaluates the final model and writes ``DIR/result.json`` last (atomically): a folder with ``result.json`` is a
finished run. Differences from ``train.py``: ``-f`` is ``DIR/train``; ``--eval-freq`` defaults to -1; the env kwargs
given on the command line are merged over the config block's ``env_kwargs`` (``train.py`` replaces them).

Resuming: with ``--save-freq N`` (``train.py``'s flag, agent-steps) the run writes checkpoints into its training
folder; if the folder of an interrupted run holds a valid one, the next ``run_one`` with the same flags resumes from it
(``train.py --resume`` semantics: same run folder, counters, schedules over the original horizon) instead of starting
over, and ``episode_metrics.csv`` continues from the checkpoint's step.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_marl.config import ConfigError, load_hyperparams
from sb3_marl.experiments.core.callbacks import METRIC_KEYS, EpisodeMetricsLogger
from sb3_marl.experiments.core.metrics import TABLE_METRICS
from sb3_marl.experiments.core.run_base import (
    EPISODES_FILE,
    EVAL_COPIES,
    begin,
    build_own_parser,
    finish,
    labels,
    launch_time,
    split_args,
    timed,
    timings,
    train_args,
    training_eval,
)
from sb3_marl.registry import get_algo
from sb3_marl.vec_env.check_nan import NonFiniteValueError


def parse(argv: Sequence[str]) -> tuple[argparse.Namespace, argparse.Namespace, argparse.ArgumentParser]:
    """
    :param argv: this command's flags and ``train.py``'s
    :return: this command's arguments, ``train.py``'s arguments and ``train.py``'s parser
    """
    own, rest, parser = split_args(argv, build_own_parser())
    if "--eval-freq" not in rest:
        rest = [*rest, "--eval-freq", "-1"]
    if any(flag in rest for flag in ("-f", "--log-folder")):
        parser.error("run_one sets the log folder itself (<--out>/train)")
    return own, train_args(parser, rest, own.out), parser


def merged_env_kwargs(args: argparse.Namespace) -> dict[str, Any] | None:
    """
    :param args: ``train.py`` arguments
    :return: the config block's ``env_kwargs`` updated with ``--env-kwargs`` (None if there is no ``--env-kwargs``)
    """
    if not args.env_kwargs:
        return args.env_kwargs
    from sb3_marl.zoo_configs import default_config_path

    config = args.conf_file or default_config_path(args.algo)
    hyperparams, _ = load_hyperparams(config, args.algo, args.env, algo_class=get_algo(args.algo))
    return {**dict(hyperparams.get("env_kwargs") or {}), **args.env_kwargs}


def evaluate_final(
    model_path: Path,
    env_id: str,
    n_episodes: int,
    seed: int,
    keys: Sequence[str] | None = None,
    deterministic_action: str | None = None,
) -> dict[str, Any]:
    """
    Deterministic evaluation of a saved model on fixed seeds (env copy ``k`` seeded ``seed + k``).

    :param model_path: the zip
    :param env_id: the env id
    :param n_episodes: copy episodes
    :param seed: base seed
    :param keys: the metrics to keep (default: Table 2's and the MAR per team)
    :param deterministic_action: MADDPG only: act with this deterministic action (``softmax`` / ``argmax``) instead
        of the one the model was trained with (it does not change training)
    :return: episode count, seed, and the means of the metrics (with ``deterministic_action`` for MADDPG)
    """
    from sb3_marl.common.joint_actor import JointActorModel
    from sb3_marl.evaluation import evaluate_episodes
    from sb3_marl.run_loading import env_for_model
    from sb3_marl.saving import load

    model = load(model_path, env=None, device="cpu")
    if deterministic_action is not None:
        if not isinstance(model, JointActorModel):
            raise ValueError(f"{model_path}: deterministic_action applies to MADDPG models, this is a {type(model).__name__}")
        model.deterministic_action = deterministic_action
    copies = max(1, min(EVAL_COPIES, n_episodes))
    env = env_for_model(model_path, env_id, n_envs=copies, seed=seed)
    try:
        result = evaluate_episodes(model, env, n_eval_episodes=n_episodes, deterministic=True, seed=seed)
    finally:
        env.close()
    summary = result.summary()
    out: dict[str, Any] = {
        "episodes": len(result.returns),
        "seed": seed,
        "seeding": f"{copies} env copies, copy k seeded {seed} + k",
        "deterministic": True,
        "mean_return": summary["mean_return"],
    }
    if isinstance(model, JointActorModel):
        out["deterministic_action"] = model.deterministic_action
    for key in keys or (*TABLE_METRICS, "MAR_defenders", "MAR_attackers"):
        out[key] = summary.get(key)
    return out


def main(argv: Sequence[str] | None = None, evaluate: Callable[..., dict[str, Any]] = evaluate_final) -> None:
    """
    Train, evaluate both ways, write ``result.json``; exit 2 on an unknown algo or env, 1 on a config error or a
    NaN stop, 130 if training was interrupted (no ``result.json`` then).

    :param argv: arguments (default: ``sys.argv[1:]``)
    :param evaluate: the final evaluation, called as :func:`evaluate_final` (a study may evaluate its own way)
    """
    own, args, parser = parse(sys.argv[1:] if argv is None else argv)
    start = launch_time(own)
    out: Path = own.out
    resumable = begin("run_one", f"{args.algo} on {args.env}", own, args, parser, args.algo)

    from sb3_marl.cli.experiment_manager import MultiAgentExperimentManager

    try:
        args.env_kwargs = merged_env_kwargs(args)
        manager = MultiAgentExperimentManager(args)
        setup = manager.setup_experiment()
    except ConfigError as err:
        print(f"run_one: config error: {err}", file=sys.stderr)
        sys.exit(1)
    if setup is None:
        print("run_one: hyperparameter optimization is not supported here", file=sys.stderr)
        sys.exit(1)
    model, saved_hyperparams = setup
    resumed_from = int(model.num_timesteps) if resumable is not None else 0  # the checkpoint's step
    metric_keys = tuple(own.metrics) if own.metrics else METRIC_KEYS
    logger = EpisodeMetricsLogger(out / EPISODES_FILE, metric_keys=metric_keys, resume=resumable is not None)
    manager.callbacks.append(logger)
    train_start = time.time()
    try:
        manager.learn(model)
    except NonFiniteValueError as err:
        print(f"run_one: stopped by --check-nan: {err}", file=sys.stderr)
        sys.exit(1)
    train_time = time.time() - train_start
    if model.num_timesteps < manager.n_timesteps:  # rl-zoo3's learn swallows KeyboardInterrupt
        print(f"run_one: interrupted at {model.num_timesteps}/{manager.n_timesteps} agent-steps", file=sys.stderr)
        sys.exit(130)
    manager.save_trained_model(model)
    model_path = Path(manager.save_path) / f"{manager.env_name}.zip"
    training = training_eval(out, own.window, own.metrics)
    final = timed(lambda: evaluate(model_path, args.env, own.final_eval_episodes, own.eval_seed, keys=own.metrics))
    result: dict[str, Any] = {
        "algo": args.algo,
        **labels(own, args, args.algo),
        "timesteps": int(model.num_timesteps),
        "requested_timesteps": int(manager.n_timesteps),
        "hyperparams": dict(args.hyperparams or {}),
        "env_kwargs": dict(args.env_kwargs or {}),
        "n_envs": int(manager.n_envs),
        "n_agents": int(manager.n_agents),
        **timings(start, train_start, train_time, int(model.num_timesteps), resumed_from),
        "model_path": os.path.relpath(model_path, out),
        "config_yml": saved_hyperparams,
        "training_eval": training,
        "final_eval": final,
    }
    finish("run_one", out, result)


if __name__ == "__main__":
    main()
