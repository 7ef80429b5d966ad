"""``python -m sb3_marl.evaluate``: evaluate a policy (random or a saved zip) over many copy episodes."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.cli.args import add_env_arguments, add_unsafe_load_argument, check_names, fail
from sb3_marl.cli.run_loading import env_for_model, find_model
from sb3_marl.evaluation import ReferencePolicy, env_summary, evaluate_episodes, random_policy, reference_policy
from sb3_marl.registry import UnknownAlgoError
from sb3_marl.saving import ScenarioMismatchError, load
from sb3_marl.team_evaluation import add_pairing_arguments, evaluate_pairing
from sb3_marl.vec_env import make_vec_env


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser"""
    p = argparse.ArgumentParser(prog="python -m sb3_marl.evaluate", description="Evaluate a multi-agent policy.")
    add_env_arguments(p)
    p.add_argument(
        "--policy",
        type=str,
        default=None,
        help="random, an env's scripted policy (e.g. greedy), or a saved .zip (default: latest run of --algo in -f)",
    )
    p.add_argument("--algo", type=str, default="ppo", help="with -f: the algorithm of the run to evaluate")
    p.add_argument("-f", "--folder", type=str, default="logs", help="log folder to take the latest run from")
    p.add_argument("-n", "--n-episodes", type=int, default=100, help="episodes (per env copy episodes)")
    p.add_argument("--n-envs", type=int, default=0, help="env copies run side by side (0: min(episodes, 50))")
    p.add_argument("--seed", type=int, default=0, help="env seed")
    p.add_argument("--stochastic", action="store_true", default=False, help="sample actions instead of the mode")
    p.add_argument("--device", type=str, default="cpu", help="torch device")
    p.add_argument("--json", action="store_true", default=False, help="print one JSON object as the last line")
    add_pairing_arguments(p)
    add_unsafe_load_argument(p)
    return p


def run(args: argparse.Namespace) -> dict[str, Any]:
    """:return: the summary of the evaluation"""
    if args.attacker is not None or args.defender is not None:  # the defense game: any attacker x defender pairing
        return evaluate_pairing(
            args.env,
            args.attacker or "rule",
            args.defender or "greedy",
            n_episodes=args.n_episodes,
            n_envs=args.n_envs,
            seed=args.seed,
            env_kwargs=args.env_kwargs,
            deterministic=not args.stochastic,
            device=args.device,
            deterministic_action=args.deterministic_action,
        )
    env: VecEnv
    n_envs = args.n_envs or min(args.n_episodes, 50)
    scripted = args.policy is not None and not args.policy.endswith(".zip")
    if scripted:
        env = make_vec_env(args.env, n_envs=n_envs, seed=args.seed, env_kwargs=args.env_kwargs)
        env.action_space.seed(args.seed)
        policy: Any = random_policy(env) if args.policy == "random" else reference_policy(env, args.policy)
        name = args.policy
    else:
        path = Path(args.policy) if args.policy else find_model(args.folder, args.algo, args.env)
        env = env_for_model(path, args.env, n_envs=n_envs, env_kwargs=args.env_kwargs, seed=args.seed)
        policy = load(path, env=env, device=args.device, algo=None if args.policy else args.algo, unsafe=args.unsafe_load)
        name = str(path)
    result = evaluate_episodes(policy, env, n_eval_episodes=args.n_episodes, deterministic=not args.stochastic)
    env.close()
    summary: dict[str, Any] = {"env": args.env, "policy": name, "seed": args.seed, **result.summary()}
    summary.update(env_summary(args.env, result.metrics))  # e.g. the odor env's SR, ASS, ASS_all, efficiency
    if isinstance(policy, ReferencePolicy):  # e.g. a planner's sum of costs and its lower bound
        summary.update(policy.summary())
    capture_steps = [s for m in result.metrics for s in m.get("capture_steps", [])]
    if capture_steps:  # the capture-time distribution (defense game)
        for q in (10, 50, 90):
            summary[f"capture_step_p{q}"] = float(np.percentile(capture_steps, q))
    return summary


def main(argv: Sequence[str] | None = None) -> None:
    """:param argv: arguments (default: ``sys.argv[1:]``)"""
    parser = build_parser()
    args = parser.parse_args(argv)
    check_names(parser, args, check_algo=args.policy is None)
    try:
        summary = run(args)
    except (UnknownAlgoError, FileNotFoundError, ScenarioMismatchError, ValueError) as err:
        fail(parser, str(err))
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        shown = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {shown}")
    if args.json:
        print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
