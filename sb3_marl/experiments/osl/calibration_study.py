"""
``python -m sb3_marl.experiments osl_calibration [--stage screen final] [--episodes 1000] [--screen-episodes 200]
[--candidates ...] [--ids ...] [--policies ...] [--results results]``: calibrate the ``OdorSource-Large-*`` ids with
the scripted heuristics, before any training.

The bars (issue 24): on every large id the blind ``sweep`` finds the source in at most 50 % of the episodes and
``surge_cast`` in at least 80 %, over 1000 fixed-seed episodes. ``screen`` runs ``sweep`` and ``surge_cast`` on each
candidate geometry (:data:`CANDIDATES`, overrides of the registered ids' kwargs) with fewer episodes at a long step
limit; ``final`` runs every heuristic on the registered ids themselves with 1000 episodes. Both read ``SR(T)`` for
several step limits ``T`` from one run, keeping each episode's first-success step. Episode ``k`` is the first episode
of copy ``k`` of a native VecEnv seeded ``seed`` (generator ``seeding.np_random(seed + k)``): the same source, start,
plume and sensor noise for every method. Cells are written to ``<results>/osl_large_calibration.json`` as they finish
(a rerun skips them); ``osl_large_calibration.md`` and ``osl_large_sr_vs_steps.png`` are rebuilt at the end.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sb3_marl.experiments.core.grid import EVAL_SEED
from sb3_marl.experiments.core.run_base import write_json
from sb3_marl.experiments.core.study import Study
from sb3_marl.experiments.osl.calibration import (
    CANDIDATES,
    HEURISTICS,
    JSON_NAME,
    SCREEN_LIMITS,
    SCREEN_POLICIES,
    SURGE_MIN_SR,
    SWEEP_MAX_SR,
    large_ids,
    load_record,
    registered_kwargs,
    run_cells,
)
from sb3_marl.experiments.osl.calibration_report import write_outputs


def run(args: argparse.Namespace) -> int:
    """
    :param args: parsed ``osl_calibration`` arguments
    :return: exit status (1 if a final cell misses a bar)
    """
    path = args.results / JSON_NAME
    args.results.mkdir(parents=True, exist_ok=True)
    ids = args.ids or large_ids()
    unknown = sorted(set(ids) - set(large_ids()))
    if unknown:
        print(f"osl_calibration: error: unknown large id(s) {unknown}; choose from {large_ids()}", file=sys.stderr)
        return 2
    command = " ".join(["python -m sb3_marl.experiments", *getattr(args, "argv", ["osl_calibration"])])
    data = load_record(path)
    data.pop("command", None)  # an older record's single command (now per stage)
    data.update(
        seeding="episode k: the first episode of copy k of a native VecEnv seeded `seed` (generator seed + k)",
        bars={"sweep_max_SR": SWEEP_MAX_SR, "surge_cast_min_SR": SURGE_MIN_SR},
        candidates={c.name: {"overrides": c.overrides, "note": c.note} for c in CANDIDATES},
    )
    write_json(path, data)
    if "screen" in args.stage:
        chosen = [c for c in CANDIDATES if c.name in args.candidates]
        cells = [
            (c.name, env_id, policy, {**registered_kwargs(env_id), **c.overrides})
            for c in chosen
            for env_id in ids
            for policy in SCREEN_POLICIES
        ]
        run_cells(data, "screen", cells, args.screen_episodes, args.seed, max(SCREEN_LIMITS), SCREEN_LIMITS, path, False)
        _record_command(path, "screen", command)
    if "final" in args.stage:
        limit = max(int(registered_kwargs(env_id).get("max_cycles", 300)) for env_id in ids)
        limits = sorted({t for t in (100, 200, 300) if t < limit} | {limit})
        cells = [("registered", env_id, policy, registered_kwargs(env_id)) for env_id in ids for policy in args.policies]
        run_cells(data, "final", cells, args.episodes, args.seed, limit, limits, path, True)
        _record_command(path, "final", command)
    failures = write_outputs(load_record(path), args.results)
    return 1 if failures else 0


def _record_command(path: Path, stage: str, command: str) -> None:
    """Keep the commands that produced a stage's cells."""
    data = load_record(path)
    commands = data.setdefault(stage, {}).setdefault("commands", [])
    if command not in commands:
        commands.append(command)
    write_json(path, data)


class OslCalibrationStudy(Study):
    """seed 001: calibrate the OdorSource-Large-* ids with the heuristics"""

    name = "osl_calibration"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The stages, their episodes, the candidates, the ids and the heuristics."""
        choices = ["screen", "final"]
        parser.add_argument("--stage", nargs="+", default=choices, choices=choices, help="what to run")
        parser.add_argument("--episodes", type=int, default=1000, help="episodes per final cell")
        parser.add_argument("--screen-episodes", type=int, default=200, help="episodes per screening cell")
        parser.add_argument("--seed", type=int, default=EVAL_SEED, help="base seed (episode k: seed + k)")
        names = [c.name for c in CANDIDATES]
        parser.add_argument("--candidates", nargs="+", default=names, choices=names, help="geometries to screen")
        parser.add_argument("--ids", nargs="+", default=None, help="large ids (default: all)")
        parser.add_argument(
            "--policies", nargs="+", default=list(HEURISTICS), choices=list(HEURISTICS), help="final heuristics"
        )
        parser.add_argument("--results", type=Path, default=Path("results"), help="results folder")

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status (1 if a final cell misses a bar, 2 on an unknown id)"""
        return run(args)
