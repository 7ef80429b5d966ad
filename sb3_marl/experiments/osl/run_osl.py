"""
``python -m sb3_marl.experiments.osl.run_osl --out DIR <run_one flags>``: one run of the odor grid, as
:mod:`sb3_marl.experiments.core.run_one` runs it, except that a large room's final model is evaluated on the fixed
episodes (:mod:`sb3_marl.experiments.osl.fixed_episodes`), keeping each episode's first-success step.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core import run_one
from sb3_marl.experiments.osl.fixed_episodes import evaluate_model_fixed, uses_fixed_episodes


def evaluate_odor(
    model_path: Path, env_id: str, n_episodes: int, seed: int, keys: Sequence[str] | None = None
) -> dict[str, Any]:
    """:return: the final evaluation: the fixed episodes for a large room, else ``run_one``'s"""
    if uses_fixed_episodes(env_id):
        return evaluate_model_fixed(model_path, env_id, n_episodes, seed, keys)
    return run_one.evaluate_final(model_path, env_id, n_episodes, seed, keys=keys)


def main(argv: Sequence[str] | None = None) -> None:
    """:param argv: ``run_one``'s arguments (default: ``sys.argv[1:]``)"""
    run_one.main(argv, evaluate=evaluate_odor)


if __name__ == "__main__":
    main()
