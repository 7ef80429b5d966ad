"""
``python -m sb3_marl.ship_pretrained RUN_DIR --command "python train.py ..."``: package a finished run as a shipped
policy (:mod:`sb3_marl.pretrained`).

The run folder is rl-zoo's, ``logs/<algo>/<env name>_<N>``: the zip ``<env name>.zip`` (a team run,
``train.py --algo teams``: ``<env name>_<team>.zip``, one per team) and ``<env name>/config.yml``, ``args.yml``
(``vecnormalize.json`` if any). They are copied to ``<root>/<algo>/<env name>_1/``, each zip without its
optimizers' state (Adam's moment estimates, about two thirds of a PPO zip; the parameter groups stay, so the zip
loads with SB3's ``exact_match`` and ``learn`` runs on, the moments starting again from zero), with the training
command given as ``command.txt`` and ``evaluation.json``: the output of
``python -m sb3_marl.evaluate --env ENV --policy pretrained -n N --seed S --json`` as ``result``, that command and
the cost of training (agent-steps from the zips, wall-clock seconds from the run's monitor files unless given). The
folder is written beside the destination and renamed into place once complete.
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch as th
from huggingface_sb3 import EnvironmentName
from stable_baselines3.common.monitor import LoadMonitorResultsError, load_results

from sb3_marl import pretrained
from sb3_marl.pretrained import RUN_ID, team_zips
from sb3_marl.registry import TEAMS_ALGO
from sb3_marl.safe_yaml import read_yaml_file

__all__ = ["evaluation_command", "main", "ship_run", "strip_optimizer_state"]

#: The files of ``<run>/<env name>/`` that are shipped (``command.txt`` is written from ``--command``).
PARAMS_FILES = ("config.yml", "args.yml", "vecnormalize.json")
#: The evaluation of the shipped policies (``trained_agents/*/*/evaluation.json``).
DEFAULT_EPISODES = 1000
DEFAULT_SEED = 12345


class ShipError(ValueError):
    """A run that cannot be packaged (the message names the file and the fix)."""


def strip_optimizer_state(source: str | Path, target: str | Path) -> list[str]:
    """
    Copy a saved zip with every optimizer's ``state`` emptied (``policy.optimizer.pth``, MADDPG's
    ``policy.actor_optimizer.pth``, ...): the ``param_groups`` stay and every other member is copied byte for byte.

    :param source: the zip
    :param target: the zip to write (not ``source``)
    :return: the members whose state was dropped
    """
    stripped = []
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename.endswith("optimizer.pth"):
                state = th.load(io.BytesIO(data), map_location="cpu", weights_only=True)
                if isinstance(state, dict) and set(state) == {"state", "param_groups"} and state["state"]:
                    buffer = io.BytesIO()
                    th.save({"state": {}, "param_groups": state["param_groups"]}, buffer)
                    data = buffer.getvalue()
                    stripped.append(info.filename)
            dst.writestr(info, data)  # the member's name, date and compression as saved
    return stripped


def evaluation_command(env_id: str, n_episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED) -> str:
    """:return: the command that scores a shipped policy (``evaluation.json``'s ``command``)"""
    return f"python -m sb3_marl.evaluate --env {env_id} --policy pretrained -n {n_episodes} --seed {seed} --json"


def _run_zips(run_dir: Path, algo: str, name: str) -> dict[str, Path]:
    """:return: the zips to ship: ``{"": <name>.zip}``, or team -> ``<name>_<team>.zip`` for a team run"""
    if algo == TEAMS_ALGO:
        zips = team_zips(run_dir, name)
        if not {"attacker", "defender"} <= set(zips):
            found = ", ".join(path.name for path in zips.values()) or "none"
            raise ShipError(
                f"{run_dir}: a team pair needs {name}_attacker.zip and {name}_defender.zip (found: {found}): is the team "
                "run finished?"
            )
        return zips
    path = run_dir / f"{name}.zip"
    if not path.is_file():
        raise ShipError(f"{run_dir}: no {path.name}: is the run finished? (a team run: pass --algo {TEAMS_ALGO})")
    return {"": path}


def _env_of(run_dir: Path, name: str) -> str:
    args_file = run_dir / name / "args.yml"
    if not args_file.is_file():
        raise ShipError(f"{args_file} is missing: pass the folder of a run written by train.py (logs/<algo>/<env>_<N>)")
    saved = read_yaml_file(args_file, what="run arguments file")
    env = saved.get("env") if isinstance(saved, dict) else None
    if not isinstance(env, str) or str(EnvironmentName(env)) != name:
        raise ShipError(f"{args_file}: its env {env!r} is not the run folder's {name}: pass the run's own folder")
    return env


def training_cost(
    zips: Sequence[Path], run_dir: Path, wall_seconds: float | None = None, note: str | None = None
) -> dict[str, Any]:
    """
    :param zips: the run's zips (a team run: each counts its own team's agent-steps)
    :param run_dir: the run folder (its monitor files give the wall-clock time when ``wall_seconds`` is not given)
    :param wall_seconds: the training time, if known
    :param note: what the machine was doing meanwhile, how the run was chosen
    :return: ``agent_steps``, ``wall_seconds`` (when known) and ``note`` (when given)
    """
    from sb3_marl.saving import read_model_metadata

    steps = sum(int((read_model_metadata(path) or {}).get("num_timesteps") or 0) for path in zips)
    cost: dict[str, Any] = {"agent_steps": steps}
    if wall_seconds is None:
        try:
            frame = load_results(str(run_dir))
            wall_seconds = float(frame["t"].max()) if len(frame) else None
        except LoadMonitorResultsError:
            wall_seconds = None
    if wall_seconds is not None:
        cost["wall_seconds"] = round(wall_seconds)
    if note:
        cost["note"] = note
    return cost


def _relocate(result: dict[str, Any], built: Path, final: Path) -> dict[str, Any]:
    """:return: the result with the zip paths of the folder it was scored in replaced by those of its final place"""
    moved = dict(result)
    for key in ("policy", "attacker", "defender"):
        value = moved.get(key)
        if isinstance(value, str) and value.startswith(str(built)):
            moved[key] = str(final) + value[len(str(built)) :]
    return moved


def ship_run(
    run_dir: str | Path,
    command: str,
    target_root: str | Path | None = None,
    algo: str | None = None,
    n_episodes: int = DEFAULT_EPISODES,
    seed: int = DEFAULT_SEED,
    wall_seconds: float | None = None,
    note: str | None = None,
    keep_optimizer: bool = False,
    force: bool = False,
    on_episode: Callable[[int], None] | None = None,
) -> Path:
    """
    Package a finished run into ``<target_root>/<algo>/<env name>_1/`` (module docstring).

    :param run_dir: the run folder, ``logs/<algo>/<env name>_<N>``
    :param command: the command that trained it (``command.txt``)
    :param target_root: the folder of the shipped policies (default: :func:`sb3_marl.pretrained.root`)
    :param algo: its algorithm (default: the name of the run folder's parent; ``teams`` for a team run)
    :param n_episodes: episodes of the evaluation
    :param seed: seed of the evaluation
    :param wall_seconds: the training time (default: from the run's monitor files)
    :param note: ``training.note`` of ``evaluation.json``
    :param keep_optimizer: ship the optimizers' state too
    :param force: replace a policy already shipped there
    :param on_episode: progress of the evaluation (:class:`sb3_marl.cli.evaluate.EpisodeProgress`)
    :return: the shipped folder
    :raises ShipError: for a folder that is not a finished run, or a destination already shipped (without ``force``)
    """
    from sb3_marl.cli.evaluate import evaluate
    from sb3_marl.registry import ALGOS
    from sb3_marl.saving import load

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ShipError(f"{run_dir} is not a folder: pass a run folder (logs/<algo>/<env>_<N>)")
    if not command.strip():
        raise ShipError("--command is empty: give the command that trained the run (python train.py --algo ...)")
    algo = algo or run_dir.parent.name
    if algo != TEAMS_ALGO and algo not in ALGOS:
        raise ShipError(f"{run_dir}: cannot tell its algorithm from {run_dir.parent.name!r}: pass --algo")
    name = run_dir.name.rsplit("_", 1)[0]
    env_id = _env_of(run_dir, name)
    zips = _run_zips(run_dir, algo, name)
    base = Path(target_root) if target_root is not None else pretrained.root()
    final = base / algo / f"{name}_{RUN_ID}"
    if final.exists() and not force:
        raise ShipError(f"{final} exists: pass --force to replace the policy shipped there")
    (base / algo).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".ship-", dir=base / algo) as tmp:
        built = Path(tmp) / final.name  # the run folder's own name: the loaders find <run>/<env name>/ beside the zip
        params = built / name
        params.mkdir(parents=True)
        shipped = {}
        for team, source in zips.items():
            shipped[team] = built / source.name
            if keep_optimizer:
                shutil.copyfile(source, shipped[team])
            else:
                strip_optimizer_state(source, shipped[team])
            load(shipped[team], device="cpu")  # the safe loader, with SB3's exact_match
        for file in PARAMS_FILES:
            if (run_dir / name / file).is_file():
                shutil.copyfile(run_dir / name / file, params / file)
        (params / "command.txt").write_text(command.strip() + "\n")
        if algo == TEAMS_ALGO:
            attacker, defender = shipped["attacker"], shipped["defender"]
            result = evaluate(
                env_id, attacker=attacker, defender=defender, n_episodes=n_episodes, seed=seed, on_episode=on_episode
            )
        else:
            result = evaluate(env_id, shipped[""], n_episodes=n_episodes, seed=seed, on_episode=on_episode)
        evaluation = {
            "command": evaluation_command(env_id, n_episodes, seed),
            "result": _relocate(result, built, final),
            "training": training_cost(list(zips.values()), run_dir, wall_seconds, note),
        }
        (built / "evaluation.json").write_text(json.dumps(evaluation, indent=2, sort_keys=True) + "\n")
        if final.exists():
            shutil.rmtree(final)
        built.rename(final)
    return final


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser"""
    p = argparse.ArgumentParser(
        prog="python -m sb3_marl.ship_pretrained",
        description="Package a finished run (one zip, or one zip per team of a train.py --algo teams run) as a shipped "
        "policy: trained_agents/<algo>/<env>_1/ with config.yml, args.yml, command.txt and evaluation.json.",
    )
    p.add_argument("run_dir", help="the run folder, logs/<algo>/<env>_<N> (logs/teams/<env>_<N> for a team run)")
    p.add_argument("--command", required=True, help="the command that trained the run (written to command.txt)")
    p.add_argument("--root", default=None, help="folder of the shipped policies (default: the package's trained_agents)")
    p.add_argument("--algo", default=None, help="the run's algorithm (default: the run folder's parent, e.g. teams)")
    p.add_argument(
        "-n",
        "--n-episodes",
        type=int,
        default=DEFAULT_EPISODES,
        help=f"episodes of the evaluation (default: {DEFAULT_EPISODES})",
    )
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"seed of the evaluation (default: {DEFAULT_SEED})")
    p.add_argument("--wall-seconds", type=float, default=None, help="training time (default: from the monitor files)")
    p.add_argument("--note", default=None, help="training.note of evaluation.json (the machine's load, the choice)")
    p.add_argument("--keep-optimizer", action="store_true", help="keep the optimizers' state in the zips")
    p.add_argument("--force", action="store_true", help="replace a policy already shipped for the algorithm and env")
    p.add_argument("--no-progress", action="store_true", help="no progress bar of the evaluation (on stderr)")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    """
    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    from sb3_marl.cli.args import fail
    from sb3_marl.cli.evaluate import EpisodeProgress
    from sb3_marl.config import ConfigError
    from sb3_marl.run_loading import LOAD_ERRORS, describe_load_error

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.n_episodes < 1:
        fail(parser, f"-n/--n-episodes must be a positive number of episodes, got {args.n_episodes}")
    progress = EpisodeProgress(args.n_episodes, disable=args.no_progress)
    try:
        final = ship_run(
            args.run_dir, args.command, args.root, algo=args.algo, n_episodes=args.n_episodes, seed=args.seed,
            wall_seconds=args.wall_seconds, note=args.note, keep_optimizer=args.keep_optimizer, force=args.force,
            on_episode=progress,
        )  # fmt: skip
    except (ShipError, ConfigError) as err:
        fail(parser, str(err))
    except LOAD_ERRORS as err:
        fail(parser, describe_load_error(err))
    finally:
        progress.close()
    evaluation = json.loads((final / "evaluation.json").read_text())
    shown = {k: v for k, v in evaluation["result"].items() if k in ("MHR", "MSR", "SR", "arrival_rate", "mean_return")}
    print(f"Shipped {final}: {json.dumps(shown, sort_keys=True)}")


if __name__ == "__main__":
    main()
