"""
Story 4: play the defense-and-attack game with scripted defenders, measure them, and watch one episode.

Seed 002's game: rule attackers fly straight at a zone at the origin; the defenders (the agents) must capture them
first. ``sb3_marl.make_vec_env`` builds the package's native VecEnv for it: one batched numpy core steps all
``n_envs`` copies at once, and every defender of every copy is one VecEnv slot (``venv.layout``: slot
``copy * n_defenders + defender``). We compare two teams of defenders on the same seeded episodes:

- random defenders, ``sb3_marl.evaluation.random_policy`` (``action_space.sample()`` per slot);
- greedy-intercept defenders, ``sb3_marl.evaluation.reference_policy(venv, "greedy")``: each defender solves the
  defender-attacker assignment from its own observation and chases its attacker's lead point.

``evaluate_episodes`` counts one episode per copy and gathers the game's end-of-episode metrics: MHR (the fraction of
attackers that hit the zone), MSR (the fraction of episodes with at least one hit) and MAR (the defenders' summed
reward). Lower MHR / MSR is a better defense. Finally a one-copy env with ``render_mode="rgb_array"`` renders a greedy
episode frame by frame into a GIF.

Run: ``python examples/defense_attack_play.py [--env DefenseAttack-3v2-v0] [--episodes 200] [--out examples_output]``;
it prints a line as each step starts and its result when it ends.

Time of the default budget: 71 s measured on 2 cores loaded by about 9 other processes (11 s of CPU time, about its
time with nothing else running).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import imageio.v2 as imageio

from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, random_policy, reference_policy


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], allow_abbrev=False)
    parser.add_argument("--env", default="DefenseAttack-3v2-v0", help="a DefenseAttack-<N>v<M>-v0 id")
    parser.add_argument("--episodes", type=int, default=200, help="evaluation episodes per policy")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes")
    parser.add_argument("--out", type=Path, default=Path("examples_output"), help="folder of the GIF")
    parser.add_argument("--gif-episodes", type=int, default=1, help="greedy episodes in the GIF (0: no GIF)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)

    # 1. 50 copies of the game in one native VecEnv; each slot is one defender of one copy.
    venv = make_vec_env(args.env, n_envs=50, seed=args.seed)
    layout = venv.layout
    print(f"{args.env}: {layout.n_copies} copies x {layout.n_agents} defenders = {venv.num_envs} slots")

    # 2. The same seeded episodes for both teams (seed= reseeds the copies before the first reset; the random
    #    policy's sampling is seeded too, so the numbers are reproducible).
    venv.action_space.seed(args.seed)
    print(f"evaluating random and greedy-intercept defenders on {args.episodes} episodes each ...", flush=True)
    random_result = evaluate_episodes(random_policy(venv), venv, n_eval_episodes=args.episodes, seed=args.seed)
    greedy_result = evaluate_episodes(reference_policy(venv, "greedy"), venv, n_eval_episodes=args.episodes, seed=args.seed)
    venv.close()
    rows = {"random": random_result.summary(), "greedy": greedy_result.summary()}

    # 3. A small table: MHR and MSR are fractions, shown as percentages; MAR is the defenders' episode reward.
    print(f"{'defenders':<10} {'episodes':>8} {'MHR':>8} {'MSR':>8} {'MAR':>9}")
    for name, s in rows.items():
        print(f"{name:<10} {int(s['episodes']):>8} {100 * s['MHR']:>7.1f}% {100 * s['MSR']:>7.1f}% {s['MAR']:>9.2f}")

    # 4. A GIF of greedy episodes: one copy, rendered offscreen; evaluate_episodes hands every frame to on_frame.
    gif_path: str | None = None
    if args.gif_episodes > 0:
        print(f"rendering {args.gif_episodes} greedy episode(s) to a GIF ...", flush=True)
        env = make_vec_env(args.env, n_envs=1, seed=args.seed, env_kwargs={"render_mode": "rgb_array"})
        frames: list[Any] = []  # (H, W, 3) uint8 arrays
        evaluate_episodes(
            reference_policy(env, "greedy"), env, n_eval_episodes=args.gif_episodes, seed=args.seed, on_frame=frames.append
        )
        # The VecEnv resets a copy as soon as its episode ends, so the frame after the last step already shows the
        # start of the next (unplayed) episode: drop it.
        frames = frames[:-1]
        env.close()
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / "defense_greedy.gif"
        imageio.mimsave(path, frames, duration=100, loop=0)
        gif_path = str(path)
        print(f"{len(frames)} frames -> {gif_path}")
    return {"env_id": args.env, "random": rows["random"], "greedy": rows["greedy"], "gif_path": gif_path}


if __name__ == "__main__":
    main()
