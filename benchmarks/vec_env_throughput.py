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

import os
import sys
from collections.abc import Sequence

import numpy as np

# Run as a script from anywhere: make the repository's `sb3_marl` and the shared harness importable.
_HERE = os.path.dirname(os.path.abspath(__file__))
for _path in (os.path.dirname(_HERE), _HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)

from harness import (  # noqa: E402
    MPE2_TAG_KWARGS,
    Runner,
    discrete_actions,
    make_mpe2_tag_env,
    measure,
    medians,
    mpe2_raw_runner,
    mpe2_stock_supersuit_runner,
    parse_args,
    report,
    vec_runner,
)

import sb3_marl  # noqa: E402

#: Set-up names, in measurement order.
SETUPS = ("raw", "stock_supersuit", "adapter")


def make_adapter_runner(rng: np.random.Generator, copies: int, seed: int) -> Runner:
    """
    :param rng: source of the pre-generated actions
    :param copies: number of env copies
    :param seed: base seed
    :return: ``sb3_marl.make_vec_env`` with padded observations
    """
    venv = sb3_marl.make_vec_env(make_mpe2_tag_env, n_envs=copies, seed=seed, pad_observations=True)
    venv.reset()
    return vec_runner("adapter", copies, venv, discrete_actions(rng, venv))


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """
    Measure the three set-ups and print a table, then the JSON result as the last line.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the JSON result as a dict
    """
    args = parse_args(argv, __doc__, seconds=2.0, copies=8, copies_help="vectorised set-ups")
    rng = np.random.default_rng(args.seed)
    runners = [
        mpe2_raw_runner("raw", rng, args.seed),
        mpe2_stock_supersuit_runner("stock_supersuit", rng, args.copies),
        make_adapter_runner(rng, args.copies, args.seed),
    ]
    rates = measure(runners, args.seconds, args.rounds)
    rate = medians(rates)
    result = {
        "raw_agent_steps_per_s": round(rate["raw"], 1),
        "stock_supersuit_agent_steps_per_s": round(rate["stock_supersuit"], 1),
        "adapter_agent_steps_per_s": round(rate["adapter"], 1),
        "ratio_adapter_over_stock": round(rate["adapter"] / rate["stock_supersuit"], 4),
    }
    header = (
        f"mpe2 simple_tag_v3 {MPE2_TAG_KWARGS}, {args.rounds} rounds x {args.seconds:g} s per set-up, discrete random actions"
    )
    report(header, rates, runners, result)
    return result


if __name__ == "__main__":
    main()
