"""
Story: MADDPG defenders for seed 002's 2-attacker / 2-defender game, from training to a deployable ONNX actor.

1. Build the native multi-agent VecEnv (one slot per defender of each copy).
2. Train ``sb3_marl.MADDPG``: a shared actor on each defender's own observation, a centralized critic over both
   defenders' observations and actions.
3. Save the zip (with the scenario recorded), load it back, check the predictions agree.
4. Evaluate against rule attackers on fixed seeds (MHR / MSR / MAR), beside random defenders.
5. Export the actor to ONNX and check onnxruntime gives the same actions as ``predict``.

Run: ``python examples/defense_maddpg.py [--timesteps 100000] [--out examples_output]``. The default budget is a
smoke run; the zoo config ``zoo_configs/maddpg.yml`` trains for real. It prints a line as each step starts.

Time of the default budget: 139 s measured on 2 cores loaded by about 9 other processes (22 s of CPU time, about its
time with nothing else running).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, random_policy
from sb3_marl.maddpg import MADDPG
from sb3_marl.onnx_export import export_onnx, onnx_predict
from sb3_marl.saving import load, save_model

ENV_ID = "DefenseAttack-2v2-v0"
#: The observation options of the zoo config: t/T, attackers listed by threat, an active flag per attacker.
OBSERVATION = {"time_in_obs": True, "attacker_order": "threat", "status_in_obs": True}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description="Train, save, reload, evaluate and export MADDPG defenders.")
    parser.add_argument("--timesteps", type=int, default=30_000, help="agent-steps of training")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("examples_output"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)  # small networks: one thread is fastest on CPU
    args.out.mkdir(parents=True, exist_ok=True)

    # 1-2. Train. The game's options that help learning (SPEC B8) are env kwargs; the evaluation is the same game.
    env = make_vec_env(ENV_ID, n_envs=16, seed=args.seed, env_kwargs={**OBSERVATION, "event_bonus": 2.0})
    model = MADDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        batch_size=256,
        train_freq=1,
        learning_starts=2_000,
        seed=args.seed,
        device="cpu",
    )
    print(f"training MADDPG for {args.timesteps} agent-steps ({env.num_envs} slots: 16 copies x 2 defenders) ...", flush=True)
    model.learn(args.timesteps)

    # 3. Save, load, same predictions.
    print("saving the zip and loading it back ...", flush=True)
    path = save_model(model, args.out / "defense_maddpg")
    loaded = load(path, device="cpu")
    obs = env.reset()
    same = bool(np.allclose(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]))

    # 4. Evaluate on fixed seeds, beside random defenders.
    print(f"evaluating MADDPG and random defenders on {args.episodes} episodes each ...", flush=True)
    eval_env = make_vec_env(ENV_ID, n_envs=50, seed=1000, env_kwargs=OBSERVATION)
    trained = evaluate_episodes(loaded, eval_env, n_eval_episodes=args.episodes, seed=1000).summary()
    eval_env.action_space.seed(args.seed)
    baseline = evaluate_episodes(random_policy(eval_env), eval_env, n_eval_episodes=args.episodes, seed=1000).summary()
    for name, summary in (("MADDPG", trained), ("random", baseline)):
        print(f"{name:>7}: MHR {summary['MHR']:6.2%}  MSR {summary['MSR']:6.2%}  MAR {summary['MAR']:8.2f}")

    # 5. Export the decentralized actor and check it against predict.
    print("exporting the actor to ONNX and comparing it with predict ...", flush=True)
    onnx_path = export_onnx(path, args.out / "defense_maddpg_actor.onnx")
    onnx_actions = onnx_predict(onnx_path, obs)
    difference = float(np.abs(onnx_actions - loaded.predict(obs, deterministic=True)[0]).max())
    print(f"saved {path}, reloaded identical: {same}; ONNX actor {onnx_path}, max |onnx - predict| = {difference:.2e}")
    env.close()
    eval_env.close()
    return {"model": path, "onnx": onnx_path, "trained": trained, "random": baseline, "same": same, "onnx_diff": difference}


if __name__ == "__main__":
    main()
