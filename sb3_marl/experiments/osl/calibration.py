"""
The measurement behind the calibration of the ``OdorSource-Large-*`` ids (issue 24): the scripted heuristics on
fixed-seed episodes of the odor env's batched core, each episode's first-success step kept, so that one run at the
largest step limit gives ``SR(T)`` for every smaller ``T``; the cells of a stage are saved to the calibration record
(a JSON file) as they finish.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.experiments.core.run_base import write_json
from sb3_marl.experiments.osl.sr_plot import sr_curve

#: The heuristics of the odor env (``envs.odor_source.policies.REFERENCE_POLICIES``); the screen runs the first two.
HEURISTICS: tuple[str, ...] = ("sweep", "surge_cast", "chemotaxis")
SCREEN_POLICIES: tuple[str, ...] = ("sweep", "surge_cast")
#: The calibration bars.
SWEEP_MAX_SR = 0.5
SURGE_MIN_SR = 0.8
#: Step limits read from every screening run (one run at the largest).
SCREEN_LIMITS: tuple[int, ...] = (200, 300, 400)
#: Episodes stepped together (one core); a policy is built per chunk, so chemotaxis's own draws restart per chunk.
CHUNK = 200
#: Heuristics that read neither odor nor wind: their episodes run without puffs, which changes none of their steps
#: (the source and the starts are drawn before the plume; ``tests/test_odor_source_large.py`` checks it).
BLIND_POLICIES: tuple[str, ...] = ("sweep",)
JSON_NAME = "osl_large_calibration.json"
MARKDOWN_NAME = "osl_large_calibration.md"
PLOT_NAME = "osl_large_sr_vs_steps.png"


@dataclass(frozen=True)
class Candidate:
    """
    :param name: short name
    :param overrides: ``OdorSourceConfig`` fields laid over every large id's registered kwargs
    :param note: what it is
    """

    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    note: str = ""


def _geometry(half_width: float, cone: float | None = 20.0) -> dict[str, Any]:
    return {
        "room_half_width": half_width,
        "source_region": ((1.0, 15.0), (1.0 - half_width, half_width - 1.0)),
        "start_region": ((16.5, 19.5), (0.5 - half_width, half_width - 0.5)),
        "start_cone": cone,
    }


#: Candidate geometries of the 20 m long hall (source x in [1, 15] m, starts x in [16.5, 19.5] m).
CANDIDATES: tuple[Candidate, ...] = (
    Candidate("20x12", _geometry(6.0), "20 m x 12 m, start cone 20 deg"),
    Candidate("20x16", _geometry(8.0), "20 m x 16 m, start cone 20 deg"),
    Candidate("20x20", _geometry(10.0), "20 m x 20 m, start cone 20 deg (the registered ids)"),
    Candidate("20x20-nocone", _geometry(10.0, None), "20 m x 20 m, starts anywhere in the start region"),
)


def large_ids() -> list[str]:
    """:return: the ``OdorSource-Large-*`` ids, in registration order"""
    import envs

    return [env_id for env_id in envs.ODOR_SOURCE_SCENARIOS if env_id.startswith("OdorSource-Large-")]


def first_success_steps(
    env_kwargs: Mapping[str, Any], policy: str, n_episodes: int, seed: int, max_steps: int, chunk: int = CHUNK
) -> np.ndarray:
    """
    Run a heuristic on fixed-seed episodes of the odor env's batched core, each up to ``max_steps`` decisions.

    :param env_kwargs: ``OdorSourceConfig`` fields (an id's registered kwargs, with overrides)
    :param policy: a name of ``REFERENCE_POLICIES`` (one of :data:`BLIND_POLICIES` runs without puffs)
    :param n_episodes: episodes; episode ``k`` uses the generator ``seeding.np_random(seed + k)``
    :param seed: base seed
    :param max_steps: decisions per episode (the step limit)
    :param chunk: episodes stepped together
    :return: ``(n_episodes,)`` the decision at which each episode first found the source, ``-1`` if it did not
    """
    from gymnasium.utils import seeding

    from envs.odor_source.config import OdorSourceConfig
    from envs.odor_source.policies import REFERENCE_POLICIES
    from envs.odor_source.scenario import OdorSourceCore

    blank = {"release_rate": 0.0} if policy in BLIND_POLICIES else {}
    config = OdorSourceConfig(**{**env_kwargs, **blank, "max_cycles": max_steps})
    out = np.full(n_episodes, -1, dtype=np.int64)
    for begin in range(0, n_episodes, chunk):
        n = min(chunk, n_episodes - begin)
        core = OdorSourceCore(config, n)
        core.reset(np.arange(n), [seeding.np_random(seed + begin + k)[0] for k in range(n)])
        actor = REFERENCE_POLICIES[policy](config, ["robot"] * (n * config.n_robots))
        episode_start = np.ones(n * config.n_robots, dtype=bool)
        first = out[begin : begin + n]
        for t in range(1, max_steps + 1):
            actions = actor(core.observations().reshape(n * config.n_robots, -1), episode_start)
            episode_start[:] = False
            _, found, _ = core.step(actions.reshape(n, config.n_robots))
            first[found & (first < 0)] = t  # a found copy keeps stepping: only its first success counts
            if (first >= 0).all():
                break
    return out


def summarize_first(first: np.ndarray, limits: Sequence[int]) -> dict[str, Any]:
    """:return: ``SR`` at each limit, and ``ASS`` (mean steps of the episodes found) within the largest"""
    curve = sr_curve(first, max(limits))
    found = first[(first > 0) & (first <= max(limits))]
    return {
        "SR": {str(t): round(float(curve[t]), 4) for t in limits},
        "ASS": round(float(found.mean()), 1) if len(found) else None,
        "episodes": len(first),
    }


def load_record(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def run_cells(
    data: dict[str, Any],
    stage: str,
    cells: Sequence[tuple[str, str, str, dict[str, Any]]],
    n_episodes: int,
    seed: int,
    max_steps: int,
    limits: Sequence[int],
    path: Path,
    keep_steps: bool,
    echo: Any = print,
) -> None:
    """
    Run the missing (label, env id, policy, kwargs) cells of a stage, saving the JSON after each.

    :param data: the calibration record (updated in place)
    :param stage: ``screen`` or ``final``
    :param cells: (candidate name or ``registered``, env id, policy, env kwargs)
    :param n_episodes: episodes per cell
    :param seed: base seed
    :param max_steps: step limit of the runs
    :param limits: step limits to read
    :param path: the JSON file
    :param keep_steps: store every episode's first-success step (the plot's input)
    :param echo: where progress lines go
    """
    meta = {"episodes": n_episodes, "seed": seed, "max_steps": max_steps, "limits": list(limits)}
    current = load_record(path)
    if any(current.get(stage, {}).get(key, value) != value for key, value in meta.items()):
        current[stage] = {}  # cells of other episodes, seeds or limits are not comparable: start the stage afresh
        write_json(path, current)
    done = current.get(stage, {}).get("cells", {})
    todo = [c for c in cells if c[2] not in done.get(c[0], {}).get(c[1], {})]
    echo(f"{stage}: {len(cells)} cells, {len(todo)} to run ({n_episodes} episodes, up to {max_steps} steps)")
    for k, (label, env_id, policy, kwargs) in enumerate(todo, 1):
        start = time.time()
        first = first_success_steps(kwargs, policy, n_episodes, seed, max_steps)
        cell = summarize_first(first, limits)
        cell["wall_s"] = round(time.time() - start, 1)
        if keep_steps:
            cell["first_success"] = first.tolist()
        # Merged into the file as it is now: another stage may be running in another process.
        current = load_record(path)
        record = current.setdefault(stage, {})
        record.update(meta)
        record.setdefault("cells", {}).setdefault(label, {}).setdefault(env_id, {})[policy] = cell
        write_json(path, current)
        data.clear()
        data.update(current)
        srs = ", ".join(f"SR({t}) {100 * v:.1f}%" for t, v in cell["SR"].items())
        echo(f"[{k}/{len(todo)}] {label} {env_id} {policy}: {srs}, ASS {cell['ASS']} ({cell['wall_s']:.0f} s)")


def registered_kwargs(env_id: str) -> dict[str, Any]:
    """:return: the constructor kwargs an id is registered with"""
    import envs

    return dict(envs.ODOR_SOURCE_SCENARIOS[env_id])
