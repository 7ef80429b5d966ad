"""
The trained policies shipped with the package, rl-zoo style: ``trained_agents/<algo>/<env name>_1/<env name>.zip``
with the run's ``<env name>/config.yml``, ``args.yml``, ``command.txt`` and the ``evaluation.json`` of the command
that scored it. A team pair (``train.py --algo teams``, Table 3) is shipped as its run folder is written:
``trained_agents/teams/<env name>_1/<env name>_<team>.zip``, one zip per team, with the same files.

The repository's top-level ``trained_agents/`` folder is the one source; it is installed as the package
``sb3_marl.trained_agents`` (setup.py), read with ``importlib.resources`` in a wheel as in the repository.
Runs are packaged into it by ``python -m sb3_marl.ship_pretrained`` (:mod:`sb3_marl.ship_pretrained`).
"""

from __future__ import annotations

import importlib.resources
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from huggingface_sb3 import EnvironmentName

from sb3_marl.registry import TEAMS_ALGO

__all__ = [
    "PACKAGE",
    "PretrainedNotFoundError",
    "PretrainedRun",
    "list_pretrained",
    "pretrained_evaluation",
    "pretrained_path",
    "pretrained_run",
    "root",
    "team_zips",
]

PACKAGE = "sb3_marl.trained_agents"
#: The run number of a shipped policy (one per algorithm and env).
RUN_ID = 1
#: Largest ``evaluation.json`` read (the shipped ones are about 1 KB).
MAX_EVALUATION_BYTES = 1 << 16


class PretrainedNotFoundError(FileNotFoundError):
    """No shipped policy for the algorithm and env asked for (the message lists those there are)."""


@dataclass(frozen=True)
class PretrainedRun:
    """
    A shipped policy.

    :param algo: its algorithm (``teams`` for a team pair)
    :param env_id: the env id it plays
    :param run_dir: its folder, ``<root>/<algo>/<env name>_1``
    :param model: the zip of a policy of every agent (``None`` for a team pair)
    :param teams: team -> zip of a team pair (empty otherwise)
    """

    algo: str
    env_id: str
    run_dir: Path
    model: Path | None = None
    teams: dict[str, Path] = field(default_factory=dict)

    @property
    def zips(self) -> list[Path]:
        """:return: every zip of the policy"""
        return [self.model] if self.model is not None else list(self.teams.values())

    @property
    def params(self) -> Path:
        """:return: the folder of ``config.yml``, ``args.yml`` and ``command.txt``"""
        return self.run_dir / _env_name(self.run_dir)


def root() -> Path:
    """:return: the folder of the shipped policies"""
    try:
        return Path(str(importlib.resources.files(PACKAGE)))
    except ModuleNotFoundError:
        # An editable install made before the mapping of setup.py existed: the repository's folder itself.
        return Path(__file__).resolve().parents[1] / "trained_agents"


def _env_name(run_dir: Path) -> str:
    return run_dir.name[: -len(f"_{RUN_ID}")]


def team_zips(run_dir: Path, env_name: str | None = None) -> dict[str, Path]:
    """
    :param run_dir: a team run folder (``train.py --algo teams``)
    :param env_name: the env id as a file stem (default: the folder's name without its run number)
    :return: team -> its zip, ``<run_dir>/<env name>_<team>.zip``, sorted by team
    """
    name = env_name if env_name is not None else run_dir.name.rsplit("_", 1)[0]
    zips = {path.stem[len(name) + 1 :]: path for path in run_dir.glob(f"{name}_*.zip") if path.is_file()}
    return dict(sorted((team, path) for team, path in zips.items() if team))


def _run_dirs() -> list[tuple[str, Path]]:
    """:return: ``(algo, run folder)`` of every shipped policy, sorted"""
    base = root()
    if not base.is_dir():
        return []
    found = []
    for algo_dir in sorted(p for p in base.iterdir() if p.is_dir() and not p.name.startswith(("_", "."))):
        for run_dir in sorted(algo_dir.glob(f"*_{RUN_ID}")):
            name = _env_name(run_dir)
            if (run_dir / f"{name}.zip").is_file() if algo_dir.name != TEAMS_ALGO else team_zips(run_dir, name):
                found.append((algo_dir.name, run_dir))
    return found


def _env_id(run_dir: Path) -> str:
    """:return: the env id a run folder was trained on (its ``evaluation.json``), else its folder's env name"""
    evaluation = _read_evaluation(run_dir)
    env = evaluation.get("result", {}).get("env") if isinstance(evaluation.get("result"), dict) else None
    return env if isinstance(env, str) else _env_name(run_dir)


def _read_evaluation(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "evaluation.json"
    if not path.is_file() or path.stat().st_size > MAX_EVALUATION_BYTES:
        return {}
    data = json.loads(path.read_text())
    return data if isinstance(data, dict) else {}


def list_pretrained() -> list[tuple[str, str]]:
    """:return: ``(algo, env id)`` of every shipped policy (``teams`` for a team pair), sorted"""
    return sorted((algo, _env_id(run_dir)) for algo, run_dir in _run_dirs())


def _describe_available() -> str:
    available = list_pretrained()
    return ", ".join(f"{algo} on {env}" for algo, env in available) if available else "none"


def pretrained_run(algo: str | None, env_id: str) -> PretrainedRun:
    """
    :param algo: algorithm, ``teams`` for a team pair (``None``: the only one shipped for ``env_id``)
    :param env_id: env id
    :return: the shipped policy
    :raises PretrainedNotFoundError: listing the shipped policies, when there is none for ``algo`` on ``env_id``
        (or several and no ``algo``)
    """
    name = EnvironmentName(env_id)
    matches = [(a, d) for a, d in _run_dirs() if d.name == f"{name}_{RUN_ID}" and algo in (None, a)]
    if not matches:
        which = f"{algo} on {env_id}" if algo else env_id
        raise PretrainedNotFoundError(f"no trained policy for {which}; available: {_describe_available()}")
    if len(matches) > 1:
        algos = ", ".join(a for a, _ in matches)
        raise PretrainedNotFoundError(f"several trained policies for {env_id} ({algos}): pass --algo")
    found, run_dir = matches[0]
    if found == TEAMS_ALGO:
        return PretrainedRun(found, env_id, run_dir, teams=team_zips(run_dir, str(name)))
    return PretrainedRun(found, env_id, run_dir, model=run_dir / f"{name}.zip")


def pretrained_path(algo: str | None, env_id: str) -> Path:
    """
    :param algo: algorithm (``None``: the only one shipped for ``env_id``)
    :param env_id: env id
    :return: the zip of the shipped policy, ``trained_agents/<algo>/<env name>_1/<env name>.zip``
    :raises PretrainedNotFoundError: listing the shipped policies, when there is none for ``algo`` on ``env_id``
        (or several and no ``algo``), or when the policy is a team pair (one zip per team: :func:`pretrained_run`)
    """
    run = pretrained_run(algo, env_id)
    if run.model is None:
        raise PretrainedNotFoundError(
            f"the trained policy for {env_id} is a team pair ({', '.join(run.teams)}), one zip per team: play it with "
            f"--algo {TEAMS_ALGO} --pretrained"
        )
    return run.model


def pretrained_evaluation(algo: str | None, env_id: str) -> dict[str, Any]:
    """
    :param algo: algorithm (``None``: the only one shipped for ``env_id``)
    :param env_id: env id
    :return: the policy's ``evaluation.json``: ``command`` (the evaluate command), ``result`` (its JSON output) and
        ``training`` (its cost), or ``{}``
    """
    return _read_evaluation(pretrained_run(algo, env_id).run_dir)
