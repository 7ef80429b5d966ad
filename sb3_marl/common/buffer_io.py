"""
Replay buffers and VecNormalize statistics on disk without pickle.

SB3 writes both with ``pickle`` (``save_replay_buffer``, ``VecNormalize.save``), and loading such a file runs
whatever code it carries (SB3#2281). Here a replay buffer is an ``.npz`` of its arrays read back with
``np.load(allow_pickle=False)``, and VecNormalize statistics are JSON. Both load *into* an object built by the
caller (the model's buffer, a VecNormalize around the env), so the file only ever supplies numbers, never types.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["load_replay_buffer_npz", "load_vecnormalize_json", "save_replay_buffer_npz", "save_vecnormalize_json"]

_META_KEY = "__buffer_io__"
_FORMAT = 2  # 2: arrays with one row per buffer slot are stored up to the filled rows only (1: whole arrays)
_DICT_SEP = "/"  # ``observations/<key>`` for the arrays of a DictReplayBuffer
#: Largest ``vecnormalize.json`` read, as the safe loader's JSON members (:data:`sb3_marl.safe_load_zip.
#: MAX_JSON_MEMBER_BYTES`): a real file holds two floats per observation entry, kilobytes.
MAX_VECNORMALIZE_BYTES = 64 * 2**20


class BufferFileError(ValueError):
    """A buffer or statistics file that does not match the object it is loaded into."""


def _buffer_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """Every array attribute of the buffer (dicts of arrays flattened as ``name/key``)."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            for key, item in value.items():
                arrays[f"{name}{_DICT_SEP}{key}"] = item
    for name, array in arrays.items():
        if array.dtype.hasobject:
            raise BufferFileError(f"buffer array {name!r} has dtype object and cannot be stored without pickle")
    return arrays


def save_replay_buffer_npz(buffer: ReplayBuffer, path: str | Path) -> Path:
    """
    Write a replay buffer's arrays and its position to an ``.npz`` file (no pickle).

    :param buffer: the buffer (``model.replay_buffer``: ReplayBuffer, DictReplayBuffer, JointReplayBuffer, ...)
    :param path: the file, written exactly at this path (no suffix is added)
    :return: the path
    """
    path = Path(path)
    arrays = _buffer_arrays(buffer)
    size = int(buffer.buffer_size)
    filled = size if buffer.full else int(buffer.pos)
    # SB3 preallocates every per-slot array at full size: storing only the filled rows keeps an early checkpoint of a
    # 5e5-slot buffer at megabytes instead of hundreds of them.
    rows = sorted(name for name, array in arrays.items() if array.ndim >= 1 and array.shape[0] == size)
    meta = {
        "format": _FORMAT,
        "class": type(buffer).__name__,
        "buffer_size": size,
        "n_envs": int(buffer.n_envs),
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
        "filled": filled,
        "row_arrays": rows,
    }
    members: dict[str, Any] = {
        _META_KEY: np.array(json.dumps(meta)),
        **{name: array[:filled] if name in rows else array for name, array in arrays.items()},
    }
    with open(path, "wb") as file:
        np.savez(file, **members)
    return path


def load_replay_buffer_npz(buffer: ReplayBuffer, path: str | Path) -> ReplayBuffer:
    """
    Fill a replay buffer from :func:`save_replay_buffer_npz`'s file (``np.load(allow_pickle=False)``).

    :param buffer: a buffer of the same class, size and number of envs (``model.replay_buffer``)
    :param path: the ``.npz`` file
    :return: the buffer
    :raises BufferFileError: naming the first array, class or size that differs
    """
    path = Path(path)
    expected = _buffer_arrays(buffer)
    with np.load(path, allow_pickle=False) as data:
        if _META_KEY not in data.files:
            raise BufferFileError(f"{path}: not a replay buffer written by save_replay_buffer_npz (no {_META_KEY})")
        meta = json.loads(str(data[_META_KEY]))
        for key in ("buffer_size", "n_envs"):
            if meta.get(key) != getattr(buffer, key):
                raise BufferFileError(f"{path}: saved {key}={meta.get(key)}, the buffer has {key}={getattr(buffer, key)}")
        if meta.get("class") != type(buffer).__name__:
            raise BufferFileError(f"{path}: saved from a {meta.get('class')}, loading into a {type(buffer).__name__}")
        saved = set(data.files) - {_META_KEY}
        if saved != set(expected):
            raise BufferFileError(f"{path}: arrays {sorted(saved)} do not match the buffer's {sorted(expected)}")
        rows = set(meta.get("row_arrays", ()))  # format 1 files store whole arrays
        filled = int(meta.get("filled", buffer.buffer_size))
        for name, target in expected.items():
            array = data[name]
            shape = (filled, *target.shape[1:]) if name in rows else target.shape
            if array.shape != shape or array.dtype != target.dtype:
                raise BufferFileError(
                    f"{path}: array {name!r} is {array.dtype}{array.shape}, the buffer expects {target.dtype}{shape}"
                )
            if name in rows:
                target[:filled] = array  # in place: dict buffers keep their dicts
            else:
                target[...] = array
    buffer.pos = int(meta["pos"])
    buffer.full = bool(meta["full"])
    return buffer


def _rms_to_json(rms: RunningMeanStd) -> dict[str, Any]:
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
        "shape": list(np.shape(rms.mean)),
    }


def _rms_from_json(rms: RunningMeanStd, data: dict[str, Any], where: str) -> None:
    shape = tuple(np.shape(rms.mean))
    if tuple(data["shape"]) != shape:
        raise BufferFileError(f"{where}: saved statistics have shape {tuple(data['shape'])}, the env has {shape}")
    rms.mean = np.asarray(data["mean"], dtype=np.float64).reshape(shape)
    rms.var = np.asarray(data["var"], dtype=np.float64).reshape(shape)
    rms.count = float(data["count"])


def save_vecnormalize_json(vec_normalize: VecNormalize, path: str | Path) -> Path:
    """
    Write VecNormalize's statistics and options as JSON (no pickle; floats round-trip exactly).

    :param vec_normalize: the wrapper
    :param path: the ``.json`` file
    :return: the path
    """
    path = Path(path)
    obs_rms: Any = vec_normalize.obs_rms
    data = {
        "format": _FORMAT,
        "obs_rms": {k: _rms_to_json(v) for k, v in obs_rms.items()} if isinstance(obs_rms, dict) else _rms_to_json(obs_rms),
        "ret_rms": _rms_to_json(vec_normalize.ret_rms),
        "returns": np.asarray(vec_normalize.returns, dtype=np.float64).tolist(),
        "clip_obs": float(vec_normalize.clip_obs),
        "clip_reward": float(vec_normalize.clip_reward),
        "gamma": float(vec_normalize.gamma),
        "epsilon": float(vec_normalize.epsilon),
        "training": bool(vec_normalize.training),
        "norm_obs": bool(vec_normalize.norm_obs),
        "norm_reward": bool(vec_normalize.norm_reward),
        "norm_obs_keys": list(vec_normalize.norm_obs_keys) if vec_normalize.norm_obs_keys is not None else None,
    }
    path.write_text(json.dumps(data, indent=1))
    return path


def load_vecnormalize_json(vec_normalize: VecNormalize, path: str | Path) -> VecNormalize:
    """
    Set a VecNormalize's statistics and options from :func:`save_vecnormalize_json`'s file.

    :param vec_normalize: a VecNormalize around the env (its observation shapes must match the file)
    :param path: the ``.json`` file
    :return: the wrapper
    :raises BufferFileError: when the file is larger than :data:`MAX_VECNORMALIZE_BYTES`, or the shapes or the
        observation keys differ
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_VECNORMALIZE_BYTES:
        raise BufferFileError(
            f"{path} is {size} bytes, more than the {MAX_VECNORMALIZE_BYTES} a VecNormalize statistics file may have: "
            "not statistics written by save_vecnormalize_json; refusing to read it"
        )
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise BufferFileError(f"{path}: not VecNormalize statistics written by save_vecnormalize_json")
    obs_rms: Any = vec_normalize.obs_rms
    if isinstance(obs_rms, dict):
        if not isinstance(data["obs_rms"], dict) or set(data["obs_rms"]) != set(obs_rms):
            raise BufferFileError(f"{path}: saved observation keys do not match the env's {sorted(obs_rms)}")
        for key, rms in obs_rms.items():
            _rms_from_json(rms, data["obs_rms"][key], f"{path} (obs key {key!r})")
    else:
        _rms_from_json(obs_rms, data["obs_rms"], str(path))
    _rms_from_json(vec_normalize.ret_rms, data["ret_rms"], f"{path} (returns)")
    returns = np.asarray(data["returns"], dtype=np.float64)
    # The running return is per env copy: keep it only when the number of envs is the same.
    vec_normalize.returns = returns if returns.shape == (vec_normalize.num_envs,) else np.zeros(vec_normalize.num_envs)
    vec_normalize.clip_obs = float(data["clip_obs"])
    vec_normalize.clip_reward = float(data["clip_reward"])
    vec_normalize.gamma = float(data["gamma"])
    vec_normalize.epsilon = float(data["epsilon"])
    vec_normalize.training = bool(data["training"])
    vec_normalize.norm_obs = bool(data["norm_obs"])
    vec_normalize.norm_reward = bool(data["norm_reward"])
    keys = data.get("norm_obs_keys")
    vec_normalize.norm_obs_keys = list(keys) if keys is not None else None
    return vec_normalize
