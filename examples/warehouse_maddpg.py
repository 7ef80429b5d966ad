"""
Story: MADDPG AGVs in seed 000's smart warehouse (2x2 shelves, 5 AGVs), from training to a GIF of the fleet.

1. Build the native multi-agent VecEnv of ``Warehouse-Small-5-v0`` (one slot per AGV of each copy).
2. Train ``sb3_marl.MADDPG`` (shared actor on each AGV's own observation, centralized critic over the copy's AGVs,
   Gumbel-softmax over the 5-way action simplex) with the zoo config's settings.
3. Save the zip and evaluate it deterministically on fixed seeds beside the scripted ``straight_line`` controller:
   the paper's average distance to targets D_ep, arrival rate at T, AGV-AGV and AGV-shelf contacts.
4. Render one episode of the trained fleet (shelves, targets, AGVs, their paths) to a GIF.

Run: ``python examples/warehouse_maddpg.py [--timesteps 100000] [--out examples_output]``. The default budget is a
smoke run; ``python -m sb3_marl.experiments warehouse`` trains for real (5000 episodes). It prints a line as each step
starts.

Time of the default budget: 138 s measured on 2 cores loaded by about 9 other processes (24 s of CPU time, about its
time with nothing else running).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch as th

from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, reference_policy
from sb3_marl.maddpg import MADDPG
from sb3_marl.run_loading import env_for_model
from sb3_marl.saving import load, save_model
from sb3_marl.video import write_video

ENV_ID = "Warehouse-Small-5-v0"
#: The seeds of the evaluation (copy k seeded EVAL_SEED + k), the same for both policies.
EVAL_SEED = 10_000


def describe(name: str, summary: dict[str, float]) -> str:
    """:return: one line of the paper's metrics"""
    return (
        f"{name:>13}: D_ep {summary['D_ep']:6.2f}  arrival at T {summary['arrival_rate']:6.1%}  "
        f"AGV-AGV {summary['collisions_agv']:5.2f}  AGV-shelf {summary['collisions_shelf']:5.2f}"
    )


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description="Train MADDPG AGVs, evaluate beside straight_line, save a GIF.")
    parser.add_argument("--timesteps", type=int, default=20_000, help="agent-steps of training (125 per episode)")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("examples_output"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)  # small networks: one thread is fastest on CPU
    args.out.mkdir(parents=True, exist_ok=True)

    # 1-2. Train with the settings of zoo_configs/maddpg.yml's Warehouse blocks (a shorter warm-up for a short run).
    env = make_vec_env(ENV_ID, n_envs=4, seed=args.seed)
    model = MADDPG(
        "MlpPolicy",
        env,
        learning_rate=3e-3,
        gamma=0.95,
        batch_size=256,
        tau=0.01,
        train_freq=1,
        learning_starts=min(8_000, args.timesteps // 2),
        seed=args.seed,
        device="cpu",
    )
    print(f"training MADDPG for {args.timesteps} agent-steps ({env.num_envs} slots: 4 copies x 5 AGVs) ...", flush=True)
    model.learn(args.timesteps)
    path = save_model(model, args.out / "warehouse_maddpg")
    env.close()

    # 3. Evaluate the saved model and the straight-line controller on the same fixed seeds.
    print(f"saved {path}; evaluating it and straight_line on {args.episodes} episodes each ...", flush=True)
    copies = min(args.episodes, 50)
    eval_env = make_vec_env(ENV_ID, n_envs=copies, seed=EVAL_SEED)
    loaded = load(path, device="cpu")
    trained = evaluate_episodes(loaded, eval_env, n_eval_episodes=args.episodes, seed=EVAL_SEED).summary()
    straight = reference_policy(eval_env, "straight_line")
    baseline = evaluate_episodes(straight, eval_env, n_eval_episodes=args.episodes, seed=EVAL_SEED).summary()
    eval_env.close()
    print(describe("MADDPG", trained))
    print(describe("straight_line", baseline))

    # 4. One rendered episode of the trained AGVs (the env the zip was trained on, rgb_array frames) as a GIF.
    print("rendering one episode of the trained AGVs to a GIF ...", flush=True)
    render_env = env_for_model(path, ENV_ID, n_envs=1, seed=EVAL_SEED, render_mode="rgb_array")
    frames: list[Any] = []
    evaluate_episodes(loaded, render_env, n_eval_episodes=1, on_frame=frames.append)
    render_env.close()
    gif = args.out / "warehouse_maddpg.gif"
    write_video(frames, str(gif), fps=10)
    print(f"saved {path} and {gif} ({len(frames)} frames)")
    return {"model": path, "gif": gif, "frames": len(frames), "trained": trained, "straight_line": baseline}


if __name__ == "__main__":
    main()
