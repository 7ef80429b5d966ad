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

import os
import sys
from collections.abc import Sequence

import numpy as np

# Run as a script from anywhere: make the repository's `sb3_marl` (and `envs`) and the shared harness importable.
_HERE = os.path.dirname(os.path.abspath(__file__))
for _path in (os.path.dirname(_HERE), _HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)

from harness import (  # noqa: E402
    MPE2_TAG_KWARGS,
    Runner,
    measure,
    medians,
    mpe2_raw_runner,
    mpe2_stock_supersuit_runner,
    parse_args,
    report,
    vec_runner,
)

import sb3_marl  # noqa: E402

#: Native defense-and-attack set-ups: name -> env id.
NATIVE_IDS = {"native_5v3": "DefenseAttack-5v3-v0", "native_6v4": "DefenseAttack-6v4-v0"}
#: Env copies of the stock SuperSuit set-up.
SUPERSUIT_COPIES = 8
#: Pre-generated action batches of the native set-ups (cycled through while timing).
N_NATIVE_BATCHES = 64
#: Set-up names, in measurement order.
SETUPS = ("native_5v3", "native_6v4", "mpe2_raw", "mpe2_supersuit")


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
    return vec_runner(name, copies, venv, [table[i] for i in range(N_NATIVE_BATCHES)])


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """
    Measure the four set-ups and print a table, then the JSON result as the last line.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``)
    :return: the JSON result as a dict
    """
    args = parse_args(argv, __doc__, seconds=1.5, copies=256, copies_help="native set-ups")
    rng = np.random.default_rng(args.seed)
    runners = [
        make_native_runner("native_5v3", rng, args.copies, args.seed),
        make_native_runner("native_6v4", rng, args.copies, args.seed),
        mpe2_raw_runner("mpe2_raw", rng, args.seed),
        mpe2_stock_supersuit_runner("mpe2_supersuit", rng, SUPERSUIT_COPIES),
    ]
    rates = measure(runners, args.seconds, args.rounds)
    rate = medians(rates)
    result: dict[str, float] = {
        "native_5v3_agent_steps_per_s": round(rate["native_5v3"], 1),
        "native_6v4_agent_steps_per_s": round(rate["native_6v4"], 1),
        "mpe2_raw_agent_steps_per_s": round(rate["mpe2_raw"], 1),
        "mpe2_supersuit_agent_steps_per_s": round(rate["mpe2_supersuit"], 1),
        "ratio_native_5v3_over_supersuit_mpe2": round(rate["native_5v3"] / rate["mpe2_supersuit"], 4),
        "ratio_native_6v4_over_supersuit_mpe2": round(rate["native_6v4"] / rate["mpe2_supersuit"], 4),
        "copies": args.copies,
    }
    header = (
        f"native: {', '.join(NATIVE_IDS.values())} x {args.copies} copies, uniform random Box actions;"
        f" mpe2 simple_tag_v3 {MPE2_TAG_KWARGS}, discrete random actions (SuperSuit: {SUPERSUIT_COPIES} copies);"
        f" {args.rounds} rounds x {args.seconds:g} s per set-up"
    )
    report(header, rates, runners, result)
    return result


if __name__ == "__main__":
    main()
