"""
Throughput of the defense-and-attack env through its native VecEnv against mpe2 ``simple_tag_v3``, in agent-steps/s.

Four set-ups, measured in one run with interleaved timed blocks (so machine noise hits them all alike):

- ``native_5v3`` / ``native_6v4``: ``sb3_marl.make_vec_env("DefenseAttack-5v3-v0" / "DefenseAttack-6v4-v0",
  n_envs=copies, seed=seed)``, the env's batched core (one slot per defender of each copy), stepped with
  pre-generated uniform random float32 actions in ``[0, 1)``; agent-steps per step = ``num_envs``;
- ``mpe2_raw``: mpe2 ``simple_tag_v3`` (4 adversaries, 2 good agents, 0 obstacles, 40 cycles, discrete actions) as a
  PettingZoo ParallelEnv stepped in a Python loop with action dicts (1 copy); agent-steps per step = live agents;
- ``mpe2_supersuit``: the same env through stock SuperSuit: ``pad_observations_v0`` + ``pettingzoo_env_to_vec_env_v1``
  + ``concat_vec_envs_v1`` (8 in-process copies, SB3 base class, reset without a seed: stock SuperSuit's SB3 wrapper
  cannot be seeded); agent-steps per step = ``num_envs``.

The median rate over the rounds is reported per set-up, and the last printed line is one JSON object
(``native_5v3_agent_steps_per_s``, ``native_6v4_agent_steps_per_s``, ``mpe2_raw_agent_steps_per_s``,
``mpe2_supersuit_agent_steps_per_s``, ``ratio_native_5v3_over_supersuit_mpe2``, ``ratio_native_6v4_over_supersuit_mpe2``,
``copies``).

Run: ``python benchmarks/env_throughput.py [--seconds 1.5] [--rounds 5] [--copies 256] [--seed 0]``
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

# Run as a script from anywhere: make the repository's `sb3_marl` (and `envs`) importable.
_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _REPO not in sys.path:
    sys.path.insert(0, _REPO)

import supersuit  # noqa: E402
from mpe2 import simple_tag_v3  # noqa: E402
from pettingzoo.utils.env import ParallelEnv  # noqa: E402

import sb3_marl  # noqa: E402

#: Native defense-and-attack set-ups: name -> env id.
NATIVE_IDS = {"native_5v3": "DefenseAttack-5v3-v0", "native_6v4": "DefenseAttack-6v4-v0"}
#: Settings of the mpe2 ``simple_tag_v3`` set-ups.
MPE2_KWARGS: dict[str, Any] = {"num_good": 2, "num_adversaries": 4, "num_obstacles": 0, "max_cycles": 40}
#: Env copies of the stock SuperSuit set-up.
SUPERSUIT_COPIES = 8
#: Pre-generated action batches of the native set-ups (cycled through while timing).
N_NATIVE_BATCHES = 64
#: Pre-generated action rows of the mpe2 set-ups (cycled through while timing).
N_MPE2_ROWS = 1024
#: Set-up names, in measurement order.
SETUPS = ("native_5v3", "native_6v4", "mpe2_raw", "mpe2_supersuit")


def make_mpe2_env() -> ParallelEnv:
    """:return: one ``simple_tag_v3`` ParallelEnv with the benchmark's settings (discrete actions)"""
    return simple_tag_v3.parallel_env(**MPE2_KWARGS)


class Runner:
    """
    One set-up: ``run(seconds)`` steps it until the time budget is spent.

    :param name: set-up name
    :param copies: env copies of the set-up (for the table)
    :param num_envs: VecEnv slots (agents stepped per step; for the table)
    :param step_block: steps the set-up ``n`` times and returns the number of agent-steps done
    :param close: releases the set-up's resources
    """

    def __init__(
        self, name: str, copies: int, num_envs: int, step_block: Callable[[int], int], close: Callable[[], None]
    ) -> None:
        self.name = name
        self.copies = copies
        self.num_envs = num_envs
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


def _vec_runner(name: str, copies: int, venv: Any, actions: Sequence[np.ndarray]) -> Runner:
    """
    :param name: set-up name
    :param copies: env copies behind ``venv``
    :param venv: an SB3 VecEnv (already reset)
    :param actions: pre-generated action arrays, each with ``num_envs`` rows
    :return: a runner stepping ``venv`` with the action arrays in turn; agent-steps per step = ``num_envs``
    """
    num_envs = int(venv.num_envs)
    n_batches = len(actions)
    state = {"t": 0}

    def step_block(n: int) -> int:
        t = state["t"]
        for _ in range(n):
            venv.step(actions[t % n_batches])
            t += 1
        state["t"] = t
        return n * num_envs

    return Runner(name, copies, num_envs, step_block, venv.close)


def make_native_runner(name: str, rng: np.random.Generator, copies: int, seed: int) -> Runner:
    """
    :param name: set-up name (a key of ``NATIVE_IDS``)
    :param rng: source of the pre-generated actions
    :param copies: env copies
    :param seed: base seed
    :return: ``sb3_marl.make_vec_env`` on the defense-and-attack env id (its native batched VecEnv)
    """
    venv = sb3_marl.make_vec_env(NATIVE_IDS[name], n_envs=copies, seed=seed)
    if type(venv).__name__ != "NativeVecEnv":
        venv.close()
        raise RuntimeError(f"{NATIVE_IDS[name]} was not built as a NativeVecEnv (got {type(venv).__name__})")
    venv.reset()
    shape = venv.action_space.shape
    assert shape is not None
    table = rng.random((N_NATIVE_BATCHES, venv.num_envs, *shape), dtype=np.float32)
    return _vec_runner(name, copies, venv, [table[i] for i in range(N_NATIVE_BATCHES)])


def make_mpe2_raw_runner(rng: np.random.Generator, seed: int) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :param seed: reset seed of the env
    :return: the raw ParallelEnv loop (1 copy); agent-steps per step = live agents
    """
    env = make_mpe2_env()
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    n_actions = int(env.action_space(agents[0]).n)
    table = rng.integers(0, n_actions, size=(N_MPE2_ROWS, len(agents)))
    action_dicts = [{a: int(row[j]) for j, a in enumerate(agents)} for row in table]
    state = {"t": 0}

    def step_block(n: int) -> int:
        t = state["t"]
        done = 0
        for _ in range(n):
            if not env.agents:
                env.reset()
            done += len(env.agents)
            env.step(action_dicts[t % N_MPE2_ROWS])
            t += 1
        state["t"] = t
        return done

    return Runner("mpe2_raw", 1, len(agents), step_block, env.close)


def make_mpe2_supersuit_runner(rng: np.random.Generator) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :return: stock SuperSuit (padding, Markov vector env, ``SUPERSUIT_COPIES`` concatenated copies, SB3 base class)
    """
    env = supersuit.pad_observations_v0(make_mpe2_env())
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    venv = supersuit.concat_vec_envs_v1(vec, SUPERSUIT_COPIES, num_cpus=0, base_class="stable_baselines3")
    venv.reset()  # unseeded: stock SuperSuit's `reset(seed=...)` crashes ('ConcatVecEnv' object has no attribute 'seed')
    table = rng.integers(0, int(venv.action_space.n), size=(N_MPE2_ROWS, int(venv.num_envs)))
    return _vec_runner("mpe2_supersuit", SUPERSUIT_COPIES, venv, [table[i] for i in range(N_MPE2_ROWS)])


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the parsed options
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--seconds", type=float, default=1.5, help="duration of one timed block per set-up (default: 1.5)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds of timed blocks (default: 5)")
    parser.add_argument("--copies", type=int, default=256, help="env copies of the native set-ups (default: 256)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and of the random actions (default: 0)")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.rounds < 1 or args.copies < 1:
        parser.error("--seconds must be > 0, --rounds and --copies >= 1")
    return args


def format_table(rates: dict[str, list[float]], runners: Sequence[Runner]) -> str:
    """
    :param rates: agent-steps per second of each round, per set-up
    :param runners: the set-ups (for their copies and slots)
    :return: a small human-readable table
    """
    lines = [f"{'set-up':<16} {'copies':>6} {'slots':>6} {'median':>12} {'min':>12} {'max':>12}  (agent-steps/s)"]
    for runner in runners:
        values = rates[runner.name]
        lines.append(
            f"{runner.name:<16} {runner.copies:>6} {runner.num_envs:>6} {statistics.median(values):>12,.0f}"
            f" {min(values):>12,.0f} {max(values):>12,.0f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """
    Measure the four set-ups and print a table, then the JSON result as the last line.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the JSON result as a dict
    """
    args = parse_args(argv)
    rng = np.random.default_rng(args.seed)
    runners: list[Runner] = []
    try:
        runners.append(make_native_runner("native_5v3", rng, args.copies, args.seed))
        runners.append(make_native_runner("native_6v4", rng, args.copies, args.seed))
        runners.append(make_mpe2_raw_runner(rng, args.seed))
        runners.append(make_mpe2_supersuit_runner(rng))
        rates: dict[str, list[float]] = {r.name: [] for r in runners}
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
    result: dict[str, float] = {
        "native_5v3_agent_steps_per_s": round(medians["native_5v3"], 1),
        "native_6v4_agent_steps_per_s": round(medians["native_6v4"], 1),
        "mpe2_raw_agent_steps_per_s": round(medians["mpe2_raw"], 1),
        "mpe2_supersuit_agent_steps_per_s": round(medians["mpe2_supersuit"], 1),
        "ratio_native_5v3_over_supersuit_mpe2": round(medians["native_5v3"] / medians["mpe2_supersuit"], 4),
        "ratio_native_6v4_over_supersuit_mpe2": round(medians["native_6v4"] / medians["mpe2_supersuit"], 4),
        "copies": args.copies,
    }
    print(
        f"native: {', '.join(NATIVE_IDS.values())} x {args.copies} copies, uniform random Box actions;"
        f" mpe2 simple_tag_v3 {MPE2_KWARGS}, discrete random actions (SuperSuit: {SUPERSUIT_COPIES} copies);"
        f" {args.rounds} rounds x {args.seconds:g} s per set-up"
    )
    print(format_table(rates, runners))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
