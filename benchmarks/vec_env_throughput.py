"""
Throughput of mpe2 ``simple_tag_v3`` (4 adversaries, 2 good agents, 0 obstacles, 40 cycles) in agent-steps per second.

Three set-ups, measured in one run with interleaved timed blocks (so machine noise hits them all alike):

- ``raw``: the PettingZoo ParallelEnv stepped in a Python loop with action dicts (1 copy);
- ``stock_supersuit``: ``pad_observations_v0`` + ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (SB3 base
  class, in-process copies);
- ``adapter``: ``sb3_marl.make_vec_env(..., pad_observations=True)`` (in-process copies).

Random discrete actions are generated before timing. The median rate over the rounds is reported per set-up, and the
last printed line is one JSON object (``raw_agent_steps_per_s``, ``stock_supersuit_agent_steps_per_s``,
``adapter_agent_steps_per_s``, ``ratio_adapter_over_stock``).

Run: ``python benchmarks/vec_env_throughput.py [--seconds 2] [--rounds 5] [--copies 8]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

# Run as a script from anywhere: make the repository's `sb3_marl` importable.
_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _REPO not in sys.path:
    sys.path.insert(0, _REPO)

import supersuit  # noqa: E402
from mpe2 import simple_tag_v3  # noqa: E402
from pettingzoo.utils.env import ParallelEnv  # noqa: E402

import sb3_marl  # noqa: E402

#: Environment settings of every set-up.
ENV_KWARGS: dict[str, Any] = {"num_good": 2, "num_adversaries": 4, "num_obstacles": 0, "max_cycles": 40}
#: Number of pre-generated action rows (cycled through while timing).
N_ACTION_ROWS = 1024
#: Set-up names, in measurement order.
SETUPS = ("raw", "stock_supersuit", "adapter")


def make_parallel_env() -> ParallelEnv:
    """:return: one ``simple_tag_v3`` ParallelEnv with the benchmark's settings (discrete actions)"""
    return simple_tag_v3.parallel_env(**ENV_KWARGS)


class Runner:
    """
    One set-up: ``run(seconds)`` steps it until the time budget is spent.

    :param name: set-up name
    :param step_block: steps the set-up ``n`` times and returns the number of agent-steps done
    :param close: releases the set-up's resources
    """

    def __init__(self, name: str, step_block: Callable[[int], int], close: Callable[[], None]) -> None:
        self.name = name
        self.step_block = step_block
        self.close = close

    def run(self, seconds: float, chunk: int = 20) -> tuple[int, float]:
        """
        :param seconds: time budget of this block
        :param chunk: env steps between two clock reads
        :return: agent-steps done and the elapsed time in seconds
        """
        agent_steps = 0
        start = time.perf_counter()
        deadline = start + seconds
        while True:
            agent_steps += self.step_block(chunk)
            now = time.perf_counter()
            if now >= deadline:
                return agent_steps, now - start


def make_raw_runner(rng: np.random.Generator, seed: int) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :param seed: reset seed of the env
    :return: the raw ParallelEnv loop (1 copy)
    """
    env = make_parallel_env()
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    n_actions = int(env.action_space(agents[0]).n)
    table = rng.integers(0, n_actions, size=(N_ACTION_ROWS, len(agents)))
    action_dicts = [{a: int(row[j]) for j, a in enumerate(agents)} for row in table]
    state = {"t": 0}

    def step_block(n: int) -> int:
        t = state["t"]
        done = 0
        for _ in range(n):
            if not env.agents:
                env.reset()
            done += len(env.agents)
            env.step(action_dicts[t % N_ACTION_ROWS])
            t += 1
        state["t"] = t
        return done

    return Runner("raw", step_block, env.close)


def _vec_runner(name: str, venv: Any, rng: np.random.Generator, n_actions: int) -> Runner:
    """
    :param name: set-up name
    :param venv: an SB3 VecEnv (already reset)
    :param rng: source of the pre-generated actions
    :param n_actions: size of the Discrete action space
    :return: a runner stepping ``venv`` with pre-generated action arrays of shape ``(num_envs,)``
    """
    num_envs = int(venv.num_envs)
    table = rng.integers(0, n_actions, size=(N_ACTION_ROWS, num_envs))
    rows = [table[i] for i in range(N_ACTION_ROWS)]
    state = {"t": 0}

    def step_block(n: int) -> int:
        t = state["t"]
        for _ in range(n):
            venv.step(rows[t % N_ACTION_ROWS])
            t += 1
        state["t"] = t
        return n * num_envs

    return Runner(name, step_block, venv.close)


def make_stock_runner(rng: np.random.Generator, copies: int) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :param copies: number of env copies
    :return: stock SuperSuit (padding, Markov vector env, concatenated copies with the SB3 base class)
    """
    env = supersuit.pad_observations_v0(make_parallel_env())
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    venv = supersuit.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    venv.reset()  # unseeded: SuperSuit 3.11's `reset(seed=...)` crashes ('ConcatVecEnv' object has no attribute 'seed')
    return _vec_runner("stock_supersuit", venv, rng, int(venv.action_space.n))


def make_adapter_runner(rng: np.random.Generator, copies: int, seed: int) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :param copies: number of env copies
    :param seed: base seed
    :return: ``sb3_marl.make_vec_env`` with padded observations
    """
    venv = sb3_marl.make_vec_env(make_parallel_env, n_envs=copies, seed=seed, pad_observations=True)
    venv.reset()
    return _vec_runner("adapter", venv, rng, int(venv.action_space.n))  # type: ignore[attr-defined]


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the parsed options
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--seconds", type=float, default=2.0, help="duration of one timed block per set-up (default: 2)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds of timed blocks (default: 5)")
    parser.add_argument("--copies", type=int, default=8, help="env copies of the vectorised set-ups (default: 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and of the random actions (default: 0)")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.rounds < 1 or args.copies < 1:
        parser.error("--seconds must be > 0, --rounds and --copies >= 1")
    return args


def format_table(rates: dict[str, list[float]], copies: int) -> str:
    """
    :param rates: agent-steps per second of each round, per set-up
    :param copies: env copies of the vectorised set-ups
    :return: a small human-readable table
    """
    copies_of = {"raw": 1, "stock_supersuit": copies, "adapter": copies}
    lines = [f"{'set-up':<16} {'copies':>6} {'median':>12} {'min':>12} {'max':>12}  (agent-steps/s)"]
    for name, values in rates.items():
        lines.append(
            f"{name:<16} {copies_of[name]:>6} {statistics.median(values):>12,.0f} {min(values):>12,.0f} {max(values):>12,.0f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """
    Measure the three set-ups and print a table, then the JSON result as the last line.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the JSON result as a dict
    """
    args = parse_args(argv)
    rng = np.random.default_rng(args.seed)
    runners = [
        make_raw_runner(rng, args.seed),
        make_stock_runner(rng, args.copies),
        make_adapter_runner(rng, args.copies, args.seed),
    ]
    rates: dict[str, list[float]] = {r.name: [] for r in runners}
    try:
        warmup = min(0.5, args.seconds)
        for runner in runners:
            runner.run(warmup)
        for round_index in range(args.rounds):
            # Rotate the order each round so no set-up always runs first (or right after the same neighbour).
            shift = round_index % len(runners)
            for runner in runners[shift:] + runners[:shift]:
                steps, elapsed = runner.run(args.seconds)
                rates[runner.name].append(steps / elapsed)
    finally:
        for runner in runners:
            runner.close()
    medians = {name: statistics.median(values) for name, values in rates.items()}
    result = {
        "raw_agent_steps_per_s": round(medians["raw"], 1),
        "stock_supersuit_agent_steps_per_s": round(medians["stock_supersuit"], 1),
        "adapter_agent_steps_per_s": round(medians["adapter"], 1),
        "ratio_adapter_over_stock": round(medians["adapter"] / medians["stock_supersuit"], 4),
    }
    print(f"mpe2 simple_tag_v3 {ENV_KWARGS}, {args.rounds} rounds x {args.seconds:g} s per set-up, discrete random actions")
    print(format_table(rates, args.copies))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
