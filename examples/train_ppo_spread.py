"""
Story 1: train one PPO policy shared by every agent of MPE's ``simple_spread_v3``.

``simple_spread`` is cooperative: N agents must cover N landmarks without colliding. ``sb3_marl.make_vec_env`` turns
``n_envs`` copies of the PettingZoo ParallelEnv into one SB3 VecEnv with one slot per agent of each copy
(``num_envs = n_envs * N``), so a plain SB3 ``PPO`` learns a single policy from every agent's experience: parameter
sharing. Each agent still acts on its own observation only, which is what ``load_and_act.py`` shows next.

The story: build the VecEnv, measure a random policy, train PPO for a small budget, measure again, save the zip with
``sb3_marl.saving.save_model`` (which records the scenario, so the env can be rebuilt from the zip alone).

Run: ``python examples/train_ppo_spread.py [--timesteps 60000] [--out examples_output]``; the returns improve further
with ``--timesteps 1000000``. It prints a line as each step starts and its result when it ends.

Time of the default budget: 39 s on 2 cores with nothing else running (CI's run of ``tests/test_examples.py``, which
runs it as a user does); 256 s (44 s of CPU) when measured on this 2-core machine loaded by about 9 other processes.
Most of it is stepping ``simple_spread`` (PettingZoo's AEC-to-parallel conversion), not PPO.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3 import PPO

from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, random_policy
from sb3_marl.saving import save_model

ENV_ID = "mpe2/simple_spread_v3"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], allow_abbrev=False)
    parser.add_argument("--timesteps", type=int, default=60_000, help="PPO budget, counted over all agent slots")
    parser.add_argument("--n-envs", type=int, default=4, help="copies of the env (each holds N agents)")
    parser.add_argument("--n-agents", type=int, default=3, help="simple_spread's N (agents = landmarks)")
    parser.add_argument("--max-cycles", type=int, default=25, help="episode length")
    parser.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per slot")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes for the before/after evaluation")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("examples_output"), help="folder for the saved zip")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (1: training logs)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    start = time.perf_counter()
    # A 64x64 MLP gains nothing from several threads, and on a busy 2-core machine torch's worker threads
    # spin-wait against each other: training ran 10x slower there with the default thread count.
    if args.threads > 0:
        th.set_num_threads(args.threads)

    # 1. The env. Extra keyword arguments of the PettingZoo env go in env_kwargs, exactly as with an SB3 env id.
    env_kwargs = {"N": args.n_agents, "max_cycles": args.max_cycles}
    venv = make_vec_env(ENV_ID, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs)
    layout = venv.layout
    print(f"{ENV_ID} {env_kwargs}: {layout.n_copies} copies x {layout.n_agents} agents {list(layout.agents)}")
    print(f"VecEnv: num_envs={venv.num_envs}, per-agent obs {venv.observation_space}, actions {venv.action_space}")

    # A separate env for evaluation, so measuring never disturbs the training rollouts.
    eval_env = make_vec_env(ENV_ID, n_envs=args.n_envs, env_kwargs=env_kwargs)
    eval_seed = args.seed + 10_000

    # 2. The baseline: uniformly random actions. One episode = one copy's episode; its return is the mean over
    #    agents of their returns (the per-agent return; simple_spread shares most of the reward anyway).
    eval_env.action_space.seed(eval_seed)  # the random policy samples from this space: make it reproducible
    print(f"evaluating a random policy on {args.eval_episodes} episodes ...", flush=True)
    before = evaluate_episodes(random_policy(eval_env), eval_env, n_eval_episodes=args.eval_episodes, seed=eval_seed)
    b = before.summary()
    print(f"before (random policy): mean per-agent return {b['mean_return']:.2f} +- {b['std_return']:.2f}")

    # 3. Train. Nothing multi-agent here: PPO sees num_envs independent slots and one shared policy.
    #    Hyperparameters follow zoo_configs/ppo.yml (gamma 0.95 for 25-step episodes); net_arch [64, 64] with Tanh is
    #    SB3's default MlpPolicy. batch_size covers one rollout of every slot in two minibatches.
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=args.n_steps * venv.num_envs // 2,
        n_epochs=10,
        gamma=0.95,
        gae_lambda=0.95,
        learning_rate=7e-4,
        ent_coef=0.01,
        clip_range=0.2,
        seed=args.seed,
        device="cpu",
        verbose=args.verbose,
    )
    print(
        f"training PPO for {args.timesteps} agent-steps ({venv.num_envs} slots x {args.n_steps} per rollout) ...", flush=True
    )
    train_start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_seconds = time.perf_counter() - train_start
    print(f"trained {model.num_timesteps} timesteps in {train_seconds:.1f} s")

    # 4. Measure again, on the same seeded episodes as the baseline, with deterministic actions.
    print(f"evaluating the trained policy on the same {args.eval_episodes} episodes ...", flush=True)
    after = evaluate_episodes(model, eval_env, n_eval_episodes=args.eval_episodes, seed=eval_seed)
    a = after.summary()
    print(f"after  (PPO, shared):   mean per-agent return {a['mean_return']:.2f} +- {a['std_return']:.2f}")

    # 5. Save. save_model writes SB3's zip plus a metadata member naming env id, env kwargs and VecEnv options.
    args.out.mkdir(parents=True, exist_ok=True)
    path = save_model(model, args.out / "ppo_simple_spread", env=venv)
    print(f"saved {path}")

    venv.close()
    eval_env.close()
    result = {
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs,
        "timesteps": int(model.num_timesteps),
        "random_mean_return": b["mean_return"],
        "random_std_return": b["std_return"],
        "trained_mean_return": a["mean_return"],
        "trained_std_return": a["std_return"],
        "improvement": a["mean_return"] - b["mean_return"],
        "model_path": str(path),
        "train_seconds": train_seconds,
        "total_seconds": time.perf_counter() - start,
    }
    print(f"improvement {result['improvement']:+.2f}; total {result['total_seconds']:.1f} s")
    return result


if __name__ == "__main__":
    main()
