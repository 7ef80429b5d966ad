"""
What the throughput benchmarks share: the mpe2 reference set-ups, the interleaved timing of set-ups, their command
line and their report.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import supersuit
from mpe2 import simple_tag_v3
from pettingzoo.utils.env import ParallelEnv

#: mpe2 ``simple_tag_v3`` settings of the reference set-ups (discrete actions).
MPE2_TAG_KWARGS: dict[str, Any] = {"num_good": 2, "num_adversaries": 4, "num_obstacles": 0, "max_cycles": 40}
#: Pre-generated action rows of the mpe2 set-ups (cycled through while timing).
N_ACTION_ROWS = 1024


def make_mpe2_tag_env() -> ParallelEnv:
    """:return: one ``simple_tag_v3`` ParallelEnv with the benchmark's settings"""
    return simple_tag_v3.parallel_env(**MPE2_TAG_KWARGS)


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


def vec_runner(name: str, copies: int, venv: Any, actions: Sequence[np.ndarray]) -> Runner:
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


def discrete_actions(rng: np.random.Generator, venv: Any) -> list[np.ndarray]:
    """:return: ``N_ACTION_ROWS`` random action arrays of shape ``(num_envs,)`` for a Discrete VecEnv"""
    table = rng.integers(0, int(venv.action_space.n), size=(N_ACTION_ROWS, int(venv.num_envs)))
    return [table[i] for i in range(N_ACTION_ROWS)]


def mpe2_raw_runner(name: str, rng: np.random.Generator, seed: int) -> Runner:
    """
    :param name: set-up name
    :param rng: source of the pre-generated actions
    :param seed: reset seed of the env
    :return: the raw ParallelEnv loop (1 copy); agent-steps per step = live agents
    """
    env = make_mpe2_tag_env()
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

    return Runner(name, 1, len(agents), step_block, env.close)


def mpe2_stock_supersuit_runner(name: str, rng: np.random.Generator, copies: int) -> Runner:
    """
    :param name: set-up name
    :param rng: source of the pre-generated actions
    :param copies: number of env copies
    :return: stock SuperSuit (padding, Markov vector env, concatenated copies with the SB3 base class)
    """
    env = supersuit.pad_observations_v0(make_mpe2_tag_env())
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    venv = supersuit.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    venv.reset()  # unseeded: SuperSuit 3.11's `reset(seed=...)` crashes ('ConcatVecEnv' object has no attribute 'seed')
    return vec_runner(name, copies, venv, discrete_actions(rng, venv))


def measure(runners: Sequence[Runner], seconds: float, rounds: int) -> dict[str, list[float]]:
    """
    Warm every set-up up, then time interleaved blocks, rotating the order each round so no set-up always runs first
    (or right after the same neighbour); the runners are closed at the end.

    :param runners: the set-ups
    :param seconds: duration of one timed block
    :param rounds: number of rounds
    :return: agent-steps per second of each round, per set-up
    """
    rates: dict[str, list[float]] = {r.name: [] for r in runners}
    try:
        for runner in runners:
            runner.run(min(0.5, seconds))
        for round_index in range(rounds):
            shift = round_index % len(runners)
            for runner in [*runners[shift:], *runners[:shift]]:
                steps, elapsed = runner.run(seconds)
                rates[runner.name].append(steps / elapsed)
    finally:
        for runner in runners:
            runner.close()
    return rates


def medians(rates: dict[str, list[float]]) -> dict[str, float]:
    """:return: the median rate of each set-up"""
    return {name: statistics.median(values) for name, values in rates.items()}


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


def parse_args(
    argv: Sequence[str] | None, doc: str | None, seconds: float, copies: int, copies_help: str
) -> argparse.Namespace:
    """
    The flags of a throughput benchmark: ``--seconds --rounds --copies --seed``.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :param doc: the benchmark's module docstring (its first line describes the command)
    :param seconds: default duration of one timed block per set-up
    :param copies: default number of env copies
    :param copies_help: which set-ups ``--copies`` sizes, for the help text
    :return: the parsed options
    """
    parser = argparse.ArgumentParser(description=doc.strip().splitlines()[0] if doc else None)
    parser.add_argument(
        "--seconds", type=float, default=seconds, help=f"duration of one timed block per set-up (default: {seconds:g})"
    )
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds of timed blocks (default: 5)")
    parser.add_argument("--copies", type=int, default=copies, help=f"env copies of the {copies_help} (default: {copies})")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and of the random actions (default: 0)")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.rounds < 1 or args.copies < 1:
        parser.error("--seconds must be > 0, --rounds and --copies >= 1")
    return args


def report(header: str, rates: dict[str, list[float]], runners: Sequence[Runner], result: dict[str, float]) -> None:
    """
    Print what was measured (``header``), the table, then ``result`` as one JSON object on the last line.

    :param header: one line naming the set-ups and the budget
    :param rates: agent-steps per second of each round, per set-up
    :param runners: the set-ups
    :param result: the figures of the JSON line
    """
    print(header)
    print(format_table(rates, runners))
    print(json.dumps(result))
