"""
Time to the paper's level: wall time and agent-steps until MADDPG defenders first match seed 002's MADDPG row.

Trains MADDPG with the zoo config of ``--env`` (``zoo_configs/maddpg.yml``, the same hyperparameters and env
options as ``train.py --algo maddpg``) and every ``--eval-every`` agent-steps evaluates the current actor
deterministically on ``--episodes`` episodes of the unshaped game on fixed seeds (copy k seeded 10000 + k). It stops
at the first evaluation whose MSR is at most the paper's (Table 2, SPEC 3.1), or at ``--max-steps``. The training
clock excludes the evaluations; both are printed. The last line is one JSON object.

Run: ``python benchmarks/time_to_paper.py --env DefenseAttack-5v3-v0 --seed 0``
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_marl import make_vec_env
from sb3_marl.config import load_hyperparams
from sb3_marl.evaluation import evaluate_episodes
from sb3_marl.maddpg import MADDPG

ROOT = Path(__file__).resolve().parent.parent
#: Seed 002, Table 2, MADDPG row (MHR, MSR) against rule attackers.
PAPER_MADDPG = {
    "DefenseAttack-2v2-v0": (0.0016, 0.0033),
    "DefenseAttack-3v2-v0": (0.0232, 0.0616),
    "DefenseAttack-5v3-v0": (0.0754, 0.3066),
    "DefenseAttack-6v4-v0": (0.0681, 0.3180),
}


class PaperLevelCallback(BaseCallback):
    """
    Evaluate every ``eval_every`` agent-steps; stop training once the evaluation's MSR reaches ``target_msr``.

    :param eval_env: the evaluation VecEnv (same env options as training)
    :param eval_every: agent-steps between evaluations
    :param episodes: episodes per evaluation
    :param target_msr: the MSR to reach
    """

    def __init__(self, eval_env: Any, eval_every: int, episodes: int, target_msr: float) -> None:
        super().__init__()
        self.eval_env, self.eval_every, self.episodes, self.target_msr = eval_env, eval_every, episodes, target_msr
        self.next_eval = eval_every
        self.eval_seconds = 0.0
        self.start = time.perf_counter()
        self.history: list[dict[str, float]] = []
        self.reached: dict[str, float] | None = None

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps < self.next_eval:
            return True
        self.next_eval += self.eval_every
        began = time.perf_counter()
        summary = evaluate_episodes(self.model, self.eval_env, n_eval_episodes=self.episodes, seed=10000).summary()
        self.eval_seconds += time.perf_counter() - began
        train_seconds = time.perf_counter() - self.start - self.eval_seconds
        point = {
            "agent_steps": float(self.num_timesteps),
            "train_seconds": round(train_seconds, 1),
            "MHR": float(summary["MHR"]),
            "MSR": float(summary["MSR"]),
        }
        self.history.append(point)
        print(f"{self.num_timesteps:>9} agent-steps  {train_seconds:7.1f} s  MHR {point['MHR']:6.2%}  MSR {point['MSR']:6.2%}")
        if point["MSR"] <= self.target_msr:
            self.reached = point
            return False
        return True


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description="Wall time until MADDPG reaches the paper's MSR.")
    parser.add_argument("--env", default="DefenseAttack-5v3-v0", choices=sorted(PAPER_MADDPG))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=50_000, help="agent-steps between evaluations")
    parser.add_argument("--episodes", type=int, default=500, help="episodes per evaluation")
    parser.add_argument("--max-steps", type=int, default=3_000_000, help="give up after this many agent-steps")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    hyperparams, _ = load_hyperparams(ROOT / "zoo_configs" / "maddpg.yml", "maddpg", args.env, algo_class=MADDPG)
    env_kwargs = hyperparams.pop("env_kwargs", {})
    n_envs = hyperparams.pop("n_envs")
    hyperparams.pop("n_timesteps", None)
    policy = hyperparams.pop("policy")
    env = make_vec_env(args.env, n_envs=n_envs, seed=args.seed, env_kwargs=env_kwargs)
    eval_env = make_vec_env(args.env, n_envs=50, seed=10000, env_kwargs=env_kwargs)
    paper_mhr, paper_msr = PAPER_MADDPG[args.env]
    model = MADDPG(policy, env, seed=args.seed, device="cpu", **hyperparams)
    callback = PaperLevelCallback(eval_env, args.eval_every, args.episodes, paper_msr)
    model.learn(args.max_steps, callback=callback)
    train_seconds = time.perf_counter() - callback.start - callback.eval_seconds
    result = {
        "env": args.env,
        "seed": args.seed,
        "paper_MHR": paper_mhr,
        "paper_MSR": paper_msr,
        "reached": callback.reached is not None,
        "agent_steps": callback.reached["agent_steps"] if callback.reached else float(model.num_timesteps),
        "train_seconds": callback.reached["train_seconds"] if callback.reached else round(train_seconds, 1),
        "agent_steps_per_s": round(model.num_timesteps / max(train_seconds, 1e-9), 1),
        "eval_seconds": round(callback.eval_seconds, 1),
        "history": callback.history,
    }
    state = "reached" if result["reached"] else "did NOT reach"
    print(
        f"{args.env} seed {args.seed}: {state} the paper's MSR {paper_msr:.2%} after {result['agent_steps']:.0f} "
        f"agent-steps, {result['train_seconds']:.0f} s of training ({result['agent_steps_per_s']:.0f} agent-steps/s)"
    )
    print(json.dumps(result))
    env.close()
    eval_env.close()
    return result


if __name__ == "__main__":
    main()
