"""
Seed 001 story: train AVW-PPO briefly on an odor-source room, compare it with surge-cast on the same seeded episodes,
and save a GIF of its search path.

AVW-PPO (:class:`sb3_marl.AVWPPO`) is PPO with an auxiliary value head and the wind-guided reward term
``w_wind * detected * cos(heading - upwind)``, trained here with ``zoo_configs/avwppo.yml``'s hyperparameters (frame
stacking 4, SPEC 2.3-2.4) on a short budget. Both policies then run the same deterministic episodes (copy k seeded
``seed + k``); the env's summary gives SR, ASS (mean steps of the successes), ASS_all (failures = 300) and the path
efficiency LB / steps. The GIF is one episode drawn by the env's renderer (concentration, puffs, wind, the path).

Run: ``python examples/odor_source_avwppo.py [--env OdorSource-Low-v0] [--timesteps 100000] [--episodes 100]
[--out examples_output]``. It prints a line as each step starts.

Time of the default budget: 58 min measured on 2 cores loaded by about 9 other processes, 57 of them training (21 min
of CPU time on torch's two threads, at most its time with nothing else running); ``--timesteps 20000`` is a shorter
look.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from envs.odor_source import summarize
from sb3_marl import AVWPPO, make_vec_env, save_model
from sb3_marl.config import load_hyperparams
from sb3_marl.evaluation import evaluate_episodes, reference_policy
from sb3_marl.run_loading import env_for_model

CONFIG = Path(__file__).resolve().parents[1] / "zoo_configs" / "avwppo.yml"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], allow_abbrev=False)
    parser.add_argument("--env", default="OdorSource-Low-v0", help="an OdorSource-* id")
    parser.add_argument("--timesteps", type=int, default=100_000, help="training steps")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per policy")
    parser.add_argument("--seed", type=int, default=0, help="training seed (evaluation: 10000 + k for copy k)")
    parser.add_argument("--gif-frames", type=int, default=300, help="frames of the GIF (300: the whole episode)")
    parser.add_argument("--out", type=Path, default=Path("examples_output"), help="folder of the zip and the GIF")
    return parser.parse_args(argv)


def train(env_id: str, timesteps: int, seed: int) -> tuple[AVWPPO, VecEnv, int]:
    """:return: the model trained with the zoo config, its training env and the frame stack"""
    hyperparams, _ = load_hyperparams(CONFIG, "avwppo", env_id, algo_class=AVWPPO)
    stack = int(hyperparams.pop("frame_stack", 1))
    n_envs = int(hyperparams.pop("n_envs", 8))
    for key in ("n_timesteps", "env_kwargs", "normalize"):
        hyperparams.pop(key, None)
    policy = hyperparams.pop("policy", "MlpPolicy")
    env: VecEnv = VecFrameStack(make_vec_env(env_id, n_envs=n_envs, seed=seed), stack)
    model = AVWPPO(policy, env, seed=seed, **hyperparams)
    model.learn(timesteps)
    return model, env, stack


def evaluate(policy: Any, env_id: str, episodes: int, stack: int, seed: int = 10_000) -> dict[str, Any]:
    """:return: the env's summary of ``episodes`` deterministic episodes (``policy``: a model or ``"surge_cast"``)"""
    copies = max(1, min(20, episodes))
    env: VecEnv = make_vec_env(env_id, n_envs=copies, seed=seed)
    if isinstance(policy, str):
        act: Any = reference_policy(env, policy)
    else:
        env = VecFrameStack(env, stack)
        act = policy
    result = evaluate_episodes(act, env, n_eval_episodes=episodes, deterministic=True, seed=seed)
    env.close()
    return summarize(result.metrics)


def save_gif(model: AVWPPO, zip_path: Path, path: Path, seed: int = 10_000, max_frames: int = 300) -> int:
    """
    One deterministic episode (its first ``max_frames`` frames) through the env's renderer (the zip's env,
    frame-stacked as in training), written with imageio.

    :return: the number of frames
    """
    import imageio.v2 as imageio

    frames: list[Any] = []
    try:
        env = stacked(env_for_model(zip_path, n_envs=1, seed=seed, render_mode="rgb_array"), model)
        env.seed(seed)
        obs = env.reset()
        frames.append(env.render())
        done = False
        while not done and len(frames) < max_frames:
            action, _ = model.predict(np.asarray(obs), deterministic=True)
            obs, _, dones, _ = env.step(action)
            done = bool(dones[0])
            if not done:  # at the end the copy has already been reset
                frames.append(env.render())
        env.close()
    except ImportError:  # an env build without its renderer module: draw the path with matplotlib instead
        frames = path_frames(model, zip_path, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, frames, duration=0.25)
    return len(frames)


def stacked(env: VecEnv, model: AVWPPO) -> VecEnv:
    """:return: ``env`` frame-stacked to the model's input (a zip saved outside ``train.py`` has no config.yml)"""
    if env.observation_space.shape == model.observation_space.shape:
        return env
    assert env.observation_space.shape is not None and model.observation_space.shape is not None
    return VecFrameStack(env, model.observation_space.shape[-1] // env.observation_space.shape[-1])


def path_frames(model: AVWPPO, zip_path: Path, seed: int) -> list[Any]:
    """:return: frames of the robot's path to the source over one deterministic episode (matplotlib, no plume)"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = stacked(env_for_model(zip_path, n_envs=1, seed=seed), model)
    env.seed(seed)
    obs = env.reset()
    core = env.core  # type: ignore[attr-defined]  # the native VecEnv's batched core (VecFrameStack forwards it)
    source, path = core.source[0].copy(), [core.pos[0, 0].copy()]
    done = False
    while not done:
        action, _ = model.predict(np.asarray(obs), deterministic=True)
        obs, _, dones, _ = env.step(action)
        done = bool(dones[0])
        if not done:  # at the end the core has already reset the copy
            path.append(core.pos[0, 0].copy())
    env.close()
    frames = []
    points = np.array(path)
    for t in range(1, len(points) + 1, max(1, len(points) // 60)):
        fig, ax = plt.subplots(figsize=(6, 3.6), dpi=60)
        ax.set_xlim(0, 10)
        ax.set_ylim(-3, 3)
        ax.set_aspect("equal")
        ax.plot(points[:t, 0], points[:t, 1], "-", color="tab:blue")
        ax.plot(*points[t - 1], "o", color="tab:blue")
        ax.plot(*source, "*", color="tab:red", markersize=14)
        ax.set_title(f"step {t - 1}")
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]  # the Agg canvas
        frames.append(rgba[..., :3].copy())
        plt.close(fig)
    return frames


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """:return: the zip and GIF paths and both summaries"""
    args = parse_args(argv)
    print(f"training AVW-PPO on {args.env} for {args.timesteps} steps ...", flush=True)
    model, env, stack = train(args.env, args.timesteps, args.seed)
    zip_path = args.out / f"avwppo_{args.env}"
    save_model(model, zip_path, env)
    print(f"saved {zip_path}.zip; evaluating AVW-PPO and surge-cast on {args.episodes} episodes each ...", flush=True)
    ours = evaluate(model, args.env, args.episodes, stack)
    surge = evaluate("surge_cast", args.env, args.episodes, stack)
    for name, s in (("AVW-PPO", ours), ("surge-cast", surge)):
        print(
            f"{name:>10}: SR {100 * s['SR']:.1f}%  ASS {s['ASS']:.1f}  ASS_all {s['ASS_all']:.1f}  "
            f"LB/steps {s['efficiency']:.3f}  collisions {s['collisions']:.2f}  ({s['episodes']} episodes)"
        )
    gif = args.out / f"avwppo_{args.env}.gif"
    print(f"drawing one episode of AVW-PPO to {gif} ...", flush=True)
    n_frames = save_gif(model, Path(f"{zip_path}.zip"), gif, max_frames=args.gif_frames)
    print(f"saved {zip_path}.zip and {gif} ({n_frames} frames)")
    return {"zip": Path(f"{zip_path}.zip"), "gif": gif, "avwppo": ours, "surge_cast": surge, "frames": n_frames}


if __name__ == "__main__":
    main()
