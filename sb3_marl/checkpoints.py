"""
Atomic checkpoints and exact resumption of a training run.

Layout of a run folder (``train.py`` writes its checkpoints into its own run folder ``logs/<algo>/<env>_<N>/``)::

    <run_dir>/checkpoints/step_<N>/model.zip            the model (:func:`sb3_marl.saving.save_model`)
                                   replay_buffer.npz    off-policy replay buffer (optional, no pickle)
                                   vecnormalize.json    VecNormalize statistics (if the env is normalized)
                                   manifest.json        written last: step, files with sha256 and size, RNG states
                                                        of torch / numpy / random / the action space, the run's
                                                        total horizon, algo, env id, seed and hyperparameters

Every file is written atomically (temporary file in the same folder, flush + fsync, ``os.replace``, fsync of the
folder), so a ``kill -9`` leaves either the old file or the new one, never half a file; the manifest comes last, so a
folder without a manifest that verifies is an interrupted write. :func:`latest_valid_checkpoint` returns the newest
checkpoint whose manifest parses and whose files exist with the recorded sha256, and reports the ones it skips
("checkpoint X is incomplete (interrupted write?); using Y instead"). The last ``keep`` complete checkpoints are kept;
older ones are deleted only once a newer one is complete.

A checkpoint is taken at the start of a rollout (``on_rollout_start``), i.e. after the model has trained on every
step collected so far and before the next env step. That is the one point where the zip, the buffer, the counters
and the RNG states describe the same moment, so resuming from it repeats the uninterrupted run exactly (bit for bit
when the env is kept in the same process; statistically otherwise, since the env's mid-episode state is not saved).

A team run (two models learning in one env, :mod:`sb3_marl.teams.team_checkpoints`) writes the same folder with one
set of files per team, named after the team (``attacker_model.zip``, ``attacker_replay_buffer.npz``, ...), and one
manifest with a ``teams`` entry; :func:`verify_checkpoint` then requires every team's zip, and the building blocks
(:func:`new_checkpoint_dir`, :func:`write_model_files`, :func:`finish_checkpoint`, :func:`load_model_files`) are the
ones :func:`write_checkpoint` and :func:`load_checkpoint` use.

Python API (used by ``train.py --resume RUN_DIR`` and by the Optuna worker to resume a killed trial)::

    model, remaining_steps = resume(run_dir, env, device="auto", force_reset=True)
    model.learn(remaining_steps, reset_num_timesteps=False, callback=AtomicCheckpointCallback(run_dir, save_freq))

``resume(run_dir: str | Path, env: VecEnv, *, device: th.device | str = "auto", force_reset: bool = True,
verbose: int | None = None) -> tuple[BaseAlgorithm, int]`` loads the latest valid checkpoint into ``env``
(restoring the replay buffer, VecNormalize statistics, the TensorBoard folder and, last, the RNG states), and
returns the model with the agent-steps left of the run's ORIGINAL horizon. ``learn(remaining,
reset_num_timesteps=False)`` then sets SB3's horizon to ``num_timesteps + remaining`` = the original horizon, so
``progress_remaining`` and every schedule continue as in the uninterrupted run. It raises
:class:`NoValidCheckpointError` when the run folder holds no valid checkpoint.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import random
import re
import shutil
import time
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

from sb3_marl.common.buffer_io import (
    load_replay_buffer_npz,
    load_vecnormalize_json,
    save_replay_buffer_npz,
    save_vecnormalize_json,
)
from sb3_marl.registry import algo_name
from sb3_marl.saving import load, save_model

__all__ = [
    "AtomicCheckpointCallback",
    "IncompleteCheckpointError",
    "NoValidCheckpointError",
    "atomic_write",
    "latest_valid_checkpoint",
    "load_checkpoint",
    "resume",
    "verify_checkpoint",
    "write_checkpoint",
]

CHECKPOINTS_FOLDER = "checkpoints"
MODEL_FILE = "model.zip"
REPLAY_BUFFER_FILE = "replay_buffer.npz"
VECNORMALIZE_FILE = "vecnormalize.json"
MANIFEST_FILE = "manifest.json"
MANIFEST_FORMAT = 1
_STEP_DIR = re.compile(r"^step_(\d+)$")
_MAX_MANIFEST_BYTES = 16 * 2**20


class IncompleteCheckpointError(ValueError):
    """A checkpoint folder whose manifest is missing or unreadable, or whose files do not match it."""


class NoValidCheckpointError(FileNotFoundError):
    """A run folder without any checkpoint that verifies."""


class CheckpointWarning(UserWarning):
    """A checkpoint was skipped because it is incomplete."""


# ------------------------------------------------------------------------------------------------ atomic files
def fsync_dir(path: str | Path) -> None:
    """
    Flush a folder's entries (new names, renames) to disk.

    :param path: the folder
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """
    Write a file so that ``path`` holds either its old content or the complete new one, even after a ``kill -9``
    or a power cut: ``write`` fills a temporary file in the same folder (same suffix, so writers that add one add
    nothing), which is fsynced, renamed over ``path`` with ``os.replace`` and followed by an fsync of the folder.

    :param path: destination
    :param write: called with the temporary path; must create that file
    :return: the destination
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        write(tmp)
        if not tmp.is_file():
            raise FileNotFoundError(f"atomic_write: the writer did not create {tmp} (for {path})")
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """:return: ``path``, written atomically with ``data`` (see :func:`atomic_write`)"""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def sha256_file(path: str | Path) -> str:
    """:return: the hex sha256 of a file"""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ------------------------------------------------------------------------------------------------- RNG states
def _space_generators(model: BaseAlgorithm) -> dict[str, Any]:
    """The action spaces whose ``sample()`` the algorithm calls (random warm-up actions, epsilon-greedy)."""
    found = {"action_space": model.action_space}
    policy_space = getattr(getattr(model, "policy", None), "action_space", None)
    if policy_space is not None and policy_space is not model.action_space:
        found["policy.action_space"] = policy_space
    return found


def get_rng_state(model: BaseAlgorithm | None = None) -> dict[str, Any]:
    """
    :param model: also record its action spaces' generators
    :return: the RNG states of torch (CPU and CUDA), numpy's global generator, ``random`` and the model's action
        spaces, as JSON data (torch states base64, numpy arrays as lists)
    """
    np_state = np.random.get_state(legacy=True)
    assert isinstance(np_state, tuple)
    version, internal, gauss = random.getstate()
    state: dict[str, Any] = {
        "torch": base64.b64encode(th.get_rng_state().numpy().tobytes()).decode("ascii"),
        "torch_cuda": [base64.b64encode(s.numpy().tobytes()).decode("ascii") for s in th.cuda.get_rng_state_all()]
        if th.cuda.is_available()
        else [],
        "numpy": {
            "bit_generator": np_state[0],
            "keys": np.asarray(np_state[1]).tolist(),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "random": [version, list(internal), gauss],
        "spaces": {},
    }
    if model is not None:
        state["spaces"] = get_space_states(model)
    return state


def get_space_states(model: BaseAlgorithm) -> dict[str, Any]:
    """:return: the generator states of the action spaces the model samples from (JSON data)"""
    return {name: space.np_random.bit_generator.state for name, space in _space_generators(model).items()}


def set_space_states(states: dict[str, Any], model: BaseAlgorithm) -> None:
    """
    Restore what :func:`get_space_states` recorded.

    :param states: the recorded states
    :param model: the model whose action spaces get them
    """
    spaces = _space_generators(model)
    for name, recorded in states.items():
        if name in spaces:
            spaces[name].np_random.bit_generator.state = recorded


def set_rng_state(state: dict[str, Any], model: BaseAlgorithm | None = None) -> None:
    """
    Restore what :func:`get_rng_state` recorded.

    :param state: the recorded states
    :param model: restore its action spaces' generators too
    """
    th.set_rng_state(th.frombuffer(bytearray(base64.b64decode(state["torch"])), dtype=th.uint8))
    if state.get("torch_cuda") and th.cuda.is_available():
        th.cuda.set_rng_state_all([th.frombuffer(bytearray(base64.b64decode(s)), dtype=th.uint8) for s in state["torch_cuda"]])
    npy = state["numpy"]
    np.random.set_state(
        (npy["bit_generator"], np.asarray(npy["keys"], dtype=np.uint32), npy["pos"], npy["has_gauss"], npy["cached_gaussian"])
    )
    version, internal, gauss = state["random"]
    random.setstate((version, tuple(internal), gauss))
    if model is not None:
        set_space_states(state.get("spaces", {}), model)


# ----------------------------------------------------------------------------------------- finding checkpoints
def checkpoints_dir(run_dir: str | Path) -> Path:
    """:return: ``<run_dir>/checkpoints``"""
    return Path(run_dir) / CHECKPOINTS_FOLDER


def checkpoint_dir(run_dir: str | Path, step: int) -> Path:
    """:return: ``<run_dir>/checkpoints/step_<step>``"""
    return checkpoints_dir(run_dir) / f"step_{int(step)}"


def list_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """:return: ``(step, folder)`` of every ``step_<N>`` folder (complete or not), oldest first"""
    root = checkpoints_dir(run_dir)
    if not root.is_dir():
        return []
    found = []
    for child in root.iterdir():
        match = _STEP_DIR.match(child.name)
        if match and child.is_dir():
            found.append((int(match.group(1)), child))
    return sorted(found)


def read_manifest(path: str | Path) -> dict[str, Any]:
    """
    :param path: a checkpoint folder
    :return: its manifest
    :raises IncompleteCheckpointError: when it is missing, too large or not a JSON object
    """
    manifest_path = Path(path) / MANIFEST_FILE
    try:
        size = manifest_path.stat().st_size
        if size > _MAX_MANIFEST_BYTES:
            raise IncompleteCheckpointError(f"{manifest_path} is {size} bytes (more than 16 MiB)")
        data = json.loads(manifest_path.read_text())
    except FileNotFoundError:
        raise IncompleteCheckpointError(f"no {MANIFEST_FILE}") from None
    except (OSError, ValueError) as err:
        raise IncompleteCheckpointError(f"{MANIFEST_FILE} is unreadable ({err})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("files"), dict):
        raise IncompleteCheckpointError(f"{MANIFEST_FILE} is not a format-{MANIFEST_FORMAT} checkpoint manifest")
    return data


def model_files(manifest: dict[str, Any]) -> list[str]:
    """
    :param manifest: a checkpoint manifest
    :return: the model zips it must list: ``model.zip`` for one model; ``<team>_model.zip`` for each team of a team
        checkpoint (a manifest with ``teams``, :mod:`sb3_marl.teams.team_checkpoints`)
    """
    teams = manifest.get("teams")
    if teams is None:
        return [MODEL_FILE]
    if not isinstance(teams, dict) or not teams:
        raise IncompleteCheckpointError(f"{MANIFEST_FILE} has a 'teams' entry that is not a mapping of teams")
    return [part_name(str(team), MODEL_FILE) for team in teams]


def part_name(prefix: str, name: str) -> str:
    """:return: a checkpoint file name with a part's prefix (``attacker_model.zip``; no prefix: ``model.zip``)"""
    return f"{prefix}_{name}" if prefix else name


def verify_checkpoint(path: str | Path) -> dict[str, Any]:
    """
    :param path: a checkpoint folder
    :return: its manifest, once every file it lists exists with the recorded size and sha256
    :raises IncompleteCheckpointError: naming the first missing or mismatching file
    """
    path = Path(path)
    manifest = read_manifest(path)
    for required in model_files(manifest):
        if required not in manifest["files"]:
            raise IncompleteCheckpointError(f"{MANIFEST_FILE} lists no {required}")
    for name, entry in manifest["files"].items():
        file = path / name
        if Path(name).name != name:
            raise IncompleteCheckpointError(f"{MANIFEST_FILE} lists {name!r}, which is not a plain file name")
        if not file.is_file():
            raise IncompleteCheckpointError(f"{name} is missing")
        size = file.stat().st_size
        if size != entry.get("size"):
            raise IncompleteCheckpointError(f"{name} is {size} bytes, the manifest says {entry.get('size')}")
        if sha256_file(file) != entry.get("sha256"):
            raise IncompleteCheckpointError(f"{name} does not match its sha256 in the manifest")
    return manifest


def latest_valid_checkpoint(run_dir: str | Path, report: Callable[[str], None] | None = None) -> Path | None:
    """
    :param run_dir: the run folder
    :param report: where the skipped checkpoints are reported (default: a :class:`CheckpointWarning`)
    :return: the newest checkpoint folder that verifies (:func:`verify_checkpoint`), or None
    """
    if report is None:

        def report(message: str) -> None:
            warnings.warn(message, CheckpointWarning, stacklevel=3)

    skipped: list[tuple[Path, str]] = []
    chosen: Path | None = None
    for _, path in reversed(list_checkpoints(run_dir)):
        try:
            verify_checkpoint(path)
        except IncompleteCheckpointError as err:
            skipped.append((path, str(err)))
            continue
        chosen = path
        break
    for path, reason in skipped:
        instead = f"using {chosen} instead" if chosen is not None else "no older valid checkpoint"
        report(f"checkpoint {path} is incomplete (interrupted write?): {reason}; {instead}")
    return chosen


# ----------------------------------------------------------------------------------------------------- writing
def tensorboard_dir(model: BaseAlgorithm) -> str | None:
    """:return: the folder the model's TensorBoard logger writes to (None without TensorBoard)"""
    if model.tensorboard_log is None:
        return None
    try:
        return str(model.logger.get_dir())
    except AttributeError:  # the logger is only configured by learn()
        return None


def write_checkpoint(
    model: BaseAlgorithm,
    run_dir: str | Path,
    save_replay_buffer: bool = False,
    info: dict[str, Any] | None = None,
    keep: int = 2,
) -> Path:
    """
    Write ``<run_dir>/checkpoints/step_<num_timesteps>/`` (see the module docstring), the manifest last, then delete
    all but the ``keep`` newest complete checkpoints and any incomplete leftover.

    :param model: the model, at a rollout boundary
    :param run_dir: the run folder
    :param save_replay_buffer: also write the replay buffer (off-policy models)
    :param info: recorded in the manifest over the defaults (``n_timesteps``: the run's total horizon, default
        ``model._total_timesteps``; ``hyperparams``, ``env_id``, ``seed``, ...)
    :param keep: complete checkpoints to keep (at least 1)
    :return: the checkpoint folder
    """
    step = int(model.num_timesteps)
    path = new_checkpoint_dir(run_dir, step)
    files = write_model_files(model, path, save_replay_buffer=save_replay_buffer)
    env = model.get_env()
    scenario = getattr(env, "scenario", {}) if env is not None else {}
    manifest: dict[str, Any] = {
        "step": step,
        "n_timesteps": int(model._total_timesteps),
        "algo": algo_name(model),
        "env_id": scenario.get("env_id"),
        "seed": model.seed,
        "hyperparams": {},
        "tensorboard_dir": tensorboard_dir(model),
        "episode_num": int(model._episode_num),
        "created": time.time(),
        **(info or {}),
        "rng": get_rng_state(model),
    }
    return finish_checkpoint(path, run_dir, manifest, files, keep=keep)


def new_checkpoint_dir(run_dir: str | Path, step: int) -> Path:
    """
    :param run_dir: the run folder
    :param step: the checkpoint's step
    :return: ``<run_dir>/checkpoints/step_<step>/``, created empty (a leftover of an interrupted run that got this
        far is replaced wholesale)
    """
    path = checkpoint_dir(run_dir, step)
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    fsync_dir(path.parent)
    return path


def write_model_files(model: BaseAlgorithm, path: Path, prefix: str = "", save_replay_buffer: bool = False) -> dict[str, Path]:
    """
    Write one model's files into a checkpoint folder, each atomically: the zip, the replay buffer (if asked and the
    model has one) and the VecNormalize statistics (if the env is normalized).

    :param model: the model, at a rollout boundary
    :param path: the checkpoint folder
    :param prefix: file name prefix (:func:`part_name`; a team's name in a team checkpoint)
    :param save_replay_buffer: also write the replay buffer
    :return: file name -> path, for the manifest
    """
    files: dict[str, Path] = {}
    env = model.get_env()
    name = part_name(prefix, MODEL_FILE)
    files[name] = atomic_write(path / name, lambda tmp: save_model(model, tmp, env))
    buffer = getattr(model, "replay_buffer", None)
    if save_replay_buffer and buffer is not None:
        name = part_name(prefix, REPLAY_BUFFER_FILE)
        files[name] = atomic_write(path / name, lambda tmp: save_replay_buffer_npz(buffer, tmp))
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        name = part_name(prefix, VECNORMALIZE_FILE)
        files[name] = atomic_write(path / name, lambda tmp: save_vecnormalize_json(vec_normalize, tmp))
    return files


def finish_checkpoint(
    path: Path, run_dir: str | Path, manifest: dict[str, Any], files: dict[str, Path], keep: int = 2
) -> Path:
    """
    Complete a checkpoint: write its manifest (the given entries, the format and every file's sha256 and size),
    atomically and last, then prune the run's older checkpoints (:func:`prune_checkpoints`).

    :param path: the checkpoint folder, holding ``files``
    :param run_dir: the run folder
    :param manifest: the manifest's entries (``step``, ``n_timesteps``, ``rng``, ...)
    :param files: file name -> path of every file of the checkpoint
    :param keep: complete checkpoints to keep (at least 1)
    :return: the checkpoint folder
    """
    manifest = {
        "format": MANIFEST_FORMAT,
        **manifest,
        "files": {name: {"sha256": sha256_file(file), "size": file.stat().st_size} for name, file in files.items()},
    }
    text = json.dumps(manifest, indent=1, sort_keys=True, default=_json_default)
    atomic_write_bytes(path / MANIFEST_FILE, text.encode())
    prune_checkpoints(run_dir, keep=keep, newest=path)
    return path


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def prune_checkpoints(run_dir: str | Path, keep: int = 2, newest: Path | None = None) -> list[Path]:
    """
    Delete complete checkpoints older than the ``keep`` newest complete ones, and incomplete folders (leftovers of
    interrupted writes) other than ``newest``. Completeness here is a manifest that parses (cheap); the full sha256
    check is :func:`latest_valid_checkpoint`'s.

    :param run_dir: the run folder
    :param keep: complete checkpoints to keep (at least 1)
    :param newest: the checkpoint just written (never deleted)
    :return: the deleted folders
    """
    keep = max(int(keep), 1)
    complete: list[Path] = []
    incomplete: list[Path] = []
    for _, path in list_checkpoints(run_dir):
        try:
            read_manifest(path)
            complete.append(path)
        except IncompleteCheckpointError:
            incomplete.append(path)
    if not complete:  # nothing to fall back on: delete nothing
        return []
    doomed = [p for p in complete[:-keep] if p != newest] + [p for p in incomplete if p != newest]
    for path in doomed:
        shutil.rmtree(path, ignore_errors=True)
    if doomed:
        fsync_dir(checkpoints_dir(run_dir))
    return doomed


class AtomicCheckpointCallback(BaseCallback):
    """
    Write a checkpoint (:func:`write_checkpoint`) every ``save_freq`` agent-steps, and one at the end of a training
    that reached its horizon.

    A subclass of ``BaseCallback`` rather than of SB3's ``CheckpointCallback``, because none of the latter's
    behaviour can be kept: it counts ``n_calls`` (env.step calls of this process, so it restarts from 0 on resume),
    saves in ``_on_step`` (mid-rollout, when the model has not trained on the steps just collected, so a resume from
    it cannot repeat the run), writes three files in place without a manifest, and pickles the replay buffer and
    VecNormalize. This one counts ``num_timesteps`` (agent-steps, continued across resumes) and saves at the start
    of a rollout, the first moment after ``num_timesteps`` crossed a multiple of ``save_freq``.

    :param run_dir: the run folder (checkpoints go to ``<run_dir>/checkpoints``)
    :param save_freq: agent-steps between checkpoints
    :param save_replay_buffer: also save the replay buffer (off-policy models)
    :param keep: complete checkpoints to keep
    :param info: recorded in every manifest (see :func:`write_checkpoint`); read at each write, so it may be filled
        after the callback is built
    :param verbose: 1: print each checkpoint's path
    """

    def __init__(
        self,
        run_dir: str | Path,
        save_freq: int,
        save_replay_buffer: bool = False,
        keep: int = 2,
        info: dict[str, Any] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if save_freq <= 0:
            raise ValueError(f"save_freq must be a positive number of agent-steps, got {save_freq}")
        self.run_dir = Path(run_dir)
        self.save_freq = int(save_freq)
        self.save_replay_buffer = save_replay_buffer
        self.keep = keep
        self.info = info if info is not None else {}
        self.last_saved_step = -1
        self._next_step = self.save_freq

    def _on_training_start(self) -> None:
        self._next_step = (self.num_timesteps // self.save_freq + 1) * self.save_freq
        self.last_saved_step = max(self.last_saved_step, -1)

    def _save(self) -> None:
        save_buffer = self.save_replay_buffer and isinstance(self.model, OffPolicyAlgorithm)
        path = write_checkpoint(self.model, self.run_dir, save_replay_buffer=save_buffer, info=self.info, keep=self.keep)
        self.last_saved_step = self.num_timesteps
        self._next_step = (self.num_timesteps // self.save_freq + 1) * self.save_freq
        if self.verbose >= 1:
            print(f"Saving checkpoint to {path}")

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self._next_step and self.num_timesteps > self.last_saved_step:
            self._save()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        # Only when learn() ran to its horizon: after an interruption mid-rollout the state is not a rollout boundary.
        if self.num_timesteps >= self.model._total_timesteps and self.num_timesteps > self.last_saved_step:
            self._save()


# ----------------------------------------------------------------------------------------------------- loading
def _vec_normalize_of(env: VecEnv | None) -> VecNormalize | None:
    return unwrap_vec_normalize(env) if env is not None else None


def load_model_files(
    path: Path,
    manifest: dict[str, Any],
    prefix: str = "",
    env: VecEnv | None = None,
    device: th.device | str = "auto",
    force_reset: bool = True,
    **kwargs: Any,
) -> BaseAlgorithm:
    """
    Load one model's files of a verified checkpoint folder (:func:`write_model_files`): the zip, its replay buffer,
    the VecNormalize statistics into ``env``'s VecNormalize. RNG states are not restored here.

    :param path: the checkpoint folder
    :param manifest: its manifest (:func:`verify_checkpoint`)
    :param prefix: the part's file name prefix
    :param env: the VecEnv to attach
    :param device: torch device
    :param force_reset: reset the env at the next ``learn``
    :param kwargs: passed to :func:`sb3_marl.saving.load`
    :return: the model
    """
    files = manifest["files"]
    model = load(path / part_name(prefix, MODEL_FILE), env=env, device=str(device), force_reset=force_reset, **kwargs)
    if part_name(prefix, REPLAY_BUFFER_FILE) in files:
        buffer = getattr(model, "replay_buffer", None)
        if buffer is None:
            raise IncompleteCheckpointError(f"{path}: has a replay buffer, but {type(model).__name__} has none")
        load_replay_buffer_npz(buffer, path / part_name(prefix, REPLAY_BUFFER_FILE))
    if part_name(prefix, VECNORMALIZE_FILE) in files and env is not None:
        vec_normalize = _vec_normalize_of(env)
        if vec_normalize is None:
            raise ValueError(
                f"{path} holds VecNormalize statistics but the env is not wrapped in VecNormalize: build the env as "
                "the run did (same `normalize` hyperparameter)"
            )
        load_vecnormalize_json(vec_normalize, path / part_name(prefix, VECNORMALIZE_FILE))
    elif env is not None and _vec_normalize_of(env) is not None:
        raise ValueError(f"{path} holds no VecNormalize statistics but the env is normalized: build it as the run did")
    return model


def load_checkpoint(
    path: str | Path,
    env: VecEnv | None = None,
    device: th.device | str = "auto",
    force_reset: bool = True,
    restore_rng: bool = True,
    **kwargs: Any,
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """
    Load one checkpoint folder: the model (with :func:`sb3_marl.saving.load`), its replay buffer, the VecNormalize
    statistics into ``env``'s VecNormalize, then the RNG states (last, because SB3's ``load`` reseeds them).

    :param path: the checkpoint folder
    :param env: the VecEnv to attach (``None``: for inspection or prediction only)
    :param device: torch device
    :param force_reset: reset the env at the next ``learn`` (True for a new env; False to keep an env that is in
        the state of the checkpoint, which makes the continuation bit-exact)
    :param restore_rng: restore the recorded RNG states
    :param kwargs: passed to :func:`sb3_marl.saving.load`
    :return: the model and the manifest
    :raises IncompleteCheckpointError: when the folder does not verify
    """
    path = Path(path)
    manifest = verify_checkpoint(path)
    if "teams" in manifest:
        raise ValueError(
            f"{path} is a team checkpoint ({', '.join(manifest['teams'])}): resume it with train.py --algo teams "
            "--resume RUN_DIR (sb3_marl.teams.team_checkpoints.resume_teams)"
        )
    model = load_model_files(path, manifest, env=env, device=device, force_reset=force_reset, **kwargs)
    model._episode_num = int(manifest.get("episode_num", model._episode_num))
    if restore_rng:
        set_rng_state(manifest["rng"], model)
    return model, manifest


def continue_tensorboard(model: BaseAlgorithm, folder: str | None) -> None:
    """Log into the run's own TensorBoard folder (SB3 would pick the newest ``<name>_<k>`` of the parent folder,
    which is another run's when several runs share it)."""
    if folder is None or model.tensorboard_log is None:
        return
    formats = ["stdout", "tensorboard"] if model.verbose >= 1 else ["tensorboard"]
    model.set_logger(configure(folder, formats))


def resume(
    run_dir: str | Path,
    env: VecEnv,
    *,
    device: th.device | str = "auto",
    force_reset: bool = True,
    verbose: int | None = None,
) -> tuple[BaseAlgorithm, int]:
    """
    Continue a run from its latest valid checkpoint (see the module docstring).

    :param run_dir: the run folder (holding ``checkpoints/``)
    :param env: the VecEnv to train in, built as the run built it (same scenario, copies, normalization)
    :param device: torch device
    :param force_reset: True for a new env (it is reset, with seed ``seed + step`` so that the resumed run does not
        replay the first episodes of the run); False for the very env the checkpoint was taken in, in its state
        (bit-exact continuation)
    :param verbose: override the recorded verbosity
    :return: the model and the agent-steps left of the run's original horizon; continue with
        ``model.learn(remaining, reset_num_timesteps=False)``
    :raises NoValidCheckpointError: when no checkpoint of ``run_dir`` verifies
    """
    path = latest_valid_checkpoint(run_dir)
    if path is None:
        raise NoValidCheckpointError(
            f"no valid checkpoint in {checkpoints_dir(run_dir)} (train with --save-freq to write checkpoints, or start "
            "a new run)"
        )
    extra: dict[str, Any] = {} if verbose is None else {"verbose": verbose}
    model, manifest = load_checkpoint(path, env=env, device=device, force_reset=force_reset, restore_rng=False, **extra)
    if force_reset and model.seed is not None:
        # load() seeded the env with the run's seed; the episodes after a resume should not repeat the first ones.
        env.seed(int(model.seed) + int(manifest["step"]))
    continue_tensorboard(model, manifest.get("tensorboard_dir"))
    set_rng_state(manifest["rng"], model)  # last: SB3's load() and env.seed() reseed
    remaining = max(int(manifest["n_timesteps"]) - int(model.num_timesteps), 0)
    return model, remaining
