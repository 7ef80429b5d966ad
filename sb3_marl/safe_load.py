"""
Loading saved zips without unpickling anything they contain.

SB3 stores every attribute that is not plain JSON (spaces, schedules, the policy class, buffer classes, the last
observation, ...) as a base64 cloudpickle blob in the zip's ``data`` member, and ``Algo.load`` unpickles each one, so
a zip from someone else can run any code (RELIABILITY.md section 3; SB3#2281). ``custom_objects`` keeps SB3 from
unpickling the keys it names, but not an extra key an attacker adds.

So the package records, at save time, a JSON description of every serialized attribute in the zip's
``sb3_marl.json`` member (:func:`describe_serialized`). At load time :func:`load_zip_safely` opens the zip itself,
reads only the members it needs (with a size cap, in memory, never extracted), and rebuilds each serialized key
from that JSON using only allow-listed classes (the registry's policies, SB3 / sb3-contrib / package buffers, SB3
schedules and action noises, torch activations and optimizers). A serialized key it does not know, or a zip without
the metadata member, is refused with :class:`UnsafeModelFileError`. SB3's own loader then runs on a copy of the zip
holding only ``data`` (payloads removed) and the ``.pth`` tensors, with ``custom_objects`` covering every serialized
key, so ``json_to_data`` unpickles nothing, and ``th.load(..., weights_only=True)`` reads the tensors.
"""

from __future__ import annotations

import base64
import enum
import io
import json
import pickle
import warnings
import zipfile
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer, RecurrentRolloutBuffer
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common import torch_layers
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer, DictRolloutBuffer, ReplayBuffer, RolloutBuffer
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_marl.common.joint_replay_buffer import JointReplayBuffer
from sb3_marl.registry import ALGOS

__all__ = [
    "MAX_JSON_MEMBER_BYTES",
    "MAX_TENSOR_MEMBER_BYTES",
    "METADATA_MEMBER",
    "UnsafeModelFileError",
    "describe_serialized",
    "json_to_space",
    "load_zip_safely",
    "read_member",
    "space_to_json",
]

METADATA_MEMBER = "sb3_marl.json"
#: Largest ``data`` or metadata member read (JSON; the last observations are in it, base64-encoded).
MAX_JSON_MEMBER_BYTES = 64 * 2**20
#: Largest ``.pth`` member read (uncompressed): a zip bomb is refused before it fills memory.
MAX_TENSOR_MEMBER_BYTES = 1 * 2**30
_VERSION_MEMBER = "_stable_baselines3_version"
_UNSAFE_HINT = (
    "If you trust this file, load it with unsafe=True (sb3_marl.saving.load(..., unsafe=True), or --unsafe-load on "
    "the command line), which uses SB3's pickle-based loader."
)
#: Serialized attributes that are only the state of an ongoing run: when they cannot be described in JSON they
#: load as ``None`` and SB3 rebuilds them at the next ``learn()`` (new ``reset()``, empty episode buffers).
RUNTIME_STATE_KEYS = frozenset(
    {"_last_obs", "_last_original_obs", "_last_episode_starts", "_last_lstm_states", "ep_info_buffer", "ep_success_buffer"}
)
#: Every attribute of SB3, sb3-contrib and the package's algorithms that SB3 may store pickled.
KNOWN_SERIALIZED_KEYS = RUNTIME_STATE_KEYS | {
    "observation_space",
    "action_space",
    "policy_class",
    "policy_kwargs",
    "learning_rate",
    "lr_schedule",
    "clip_range",
    "clip_range_vf",
    "exploration_schedule",
    "rollout_buffer_class",
    "rollout_buffer_kwargs",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "train_freq",
    "action_noise",
    "target_entropy",
    "ent_coef",
    "target_kl",
    "n_steps",
}
_MAX_DEPTH = 50


class UnsafeModelFileError(ValueError):
    """A zip that cannot be loaded without unpickling (unknown serialized key, no metadata, pickled tensors, too big)."""


# ------------------------------------------------------------------------------------------------- spaces
def space_to_json(space: spaces.Space) -> dict[str, Any]:
    """:return: a JSON description of a Box / Discrete / MultiDiscrete / MultiBinary / Dict / Tuple space"""
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": np.asarray(space.low).tolist(),
            "high": np.asarray(space.high).tolist(),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": np.asarray(space.nvec).tolist(), "dtype": str(space.dtype)}
    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": np.asarray(space.n).tolist()}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {key: space_to_json(sub) for key, sub in space.spaces.items()}}
    if isinstance(space, spaces.Tuple):
        return {"type": "Tuple", "spaces": [space_to_json(sub) for sub in space.spaces]}
    return {"type": type(space).__name__, "repr": repr(space)}


def _numeric_dtype(name: Any, where: str) -> np.dtype:
    try:
        dtype = np.dtype(str(name))
    except TypeError as err:
        raise UnsafeModelFileError(f"{where}: unknown dtype {name!r}") from err
    if dtype.kind not in "biuf":
        raise UnsafeModelFileError(f"{where}: dtype {dtype} is not a numeric type")
    return dtype


def json_to_space(data: dict[str, Any], where: str = "space") -> spaces.Space:
    """
    Inverse of :func:`space_to_json`.

    :param data: the JSON description
    :param where: what is being read (for error messages)
    :return: the space
    :raises UnsafeModelFileError: for a space type that JSON does not describe
    """
    kind = data.get("type") if isinstance(data, dict) else None
    if kind == "Box":
        dtype = _numeric_dtype(data["dtype"], where)
        shape = tuple(int(n) for n in data["shape"])
        low = np.asarray(data["low"], dtype=dtype).reshape(shape)
        high = np.asarray(data["high"], dtype=dtype).reshape(shape)
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    if kind == "Discrete":
        return spaces.Discrete(int(data["n"]), start=int(data.get("start", 0)))
    if kind == "MultiDiscrete":
        dtype = _numeric_dtype(data.get("dtype", "int64"), where)
        return spaces.MultiDiscrete(np.asarray(data["nvec"], dtype=np.int64), dtype=dtype)
    if kind == "MultiBinary":
        n = data["n"]
        return spaces.MultiBinary(n if isinstance(n, int) else [int(k) for k in n])
    if kind == "Dict":
        return spaces.Dict({key: json_to_space(sub, f"{where}.{key}") for key, sub in data["spaces"].items()})
    if kind == "Tuple":
        return spaces.Tuple([json_to_space(sub, f"{where}[{i}]") for i, sub in enumerate(data["spaces"])])
    raise UnsafeModelFileError(f"{where}: a {kind} space cannot be rebuilt from JSON. {_UNSAFE_HINT}")


# ------------------------------------------------------------------------------------------ allow-lists
def _class_name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _allowed_types() -> dict[str, type]:
    """Classes a saved attribute may name (``policy_class``, buffer classes, ``activation_fn``, ...)."""
    classes: list[type] = [
        *(policy for algo in ALGOS.values() for policy in getattr(algo, "policy_aliases", {}).values()),
        *(ReplayBuffer, DictReplayBuffer, RolloutBuffer, DictRolloutBuffer, HerReplayBuffer, JointReplayBuffer),
        *(RecurrentRolloutBuffer, RecurrentDictRolloutBuffer, MaskableRolloutBuffer, MaskableDictRolloutBuffer),
        *(getattr(th.nn, name) for name in "ReLU Tanh ELU LeakyReLU GELU SiLU Sigmoid Softplus Mish Identity".split()),
        *(getattr(th.optim, name) for name in "Adam AdamW RMSprop SGD".split()),
        RMSpropTFLike,
        *(torch_layers.FlattenExtractor, torch_layers.NatureCNN, torch_layers.CombinedExtractor),
        *(np.float16, np.float32, np.float64),  # action noises keep their dtype
    ]
    return {_class_name(cls): cls for cls in classes}


def _allowed_instances() -> dict[str, type]:
    """Classes whose instances are rebuilt from JSON attributes (schedules, action noises, named tuples, enums)."""
    classes: list[type] = [
        *(FloatSchedule, ConstantSchedule, LinearSchedule),
        *(NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise),
        *(TrainFreq, TrainFrequencyUnit, RNNStates),
    ]
    return {_class_name(cls): cls for cls in classes}


# ----------------------------------------------------------------------------------------------- codec
class _NotDescribable(TypeError):
    pass


def _array_to_json(array: np.ndarray) -> dict[str, Any]:
    if array.dtype.hasobject or array.dtype.kind not in "biufc":
        raise _NotDescribable(f"array of dtype {array.dtype}")
    # tobytes() is C order whatever the layout (np.ascontiguousarray would turn a 0-d array into a 1-d one)
    return {"dtype": array.dtype.str, "shape": list(array.shape), "base64": base64.b64encode(array.tobytes()).decode()}


def _array_from_json(data: dict[str, Any], where: str) -> np.ndarray:
    dtype = np.dtype(str(data["dtype"]))
    if dtype.hasobject or dtype.kind not in "biufc":
        raise UnsafeModelFileError(f"{where}: array dtype {dtype} is not numeric")
    shape = tuple(int(n) for n in data["shape"])
    raw = base64.b64decode(str(data["base64"]).encode(), validate=True)
    if len(raw) != int(np.prod(shape, dtype=np.int64)) * dtype.itemsize:
        raise UnsafeModelFileError(f"{where}: array data does not match its shape {shape} and dtype {dtype}")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


_NOT_A_LEAF = object()


def _encode_leaf(value: Any, types: dict[str, type]) -> Any:
    """JSON for a value without children, or ``_NOT_A_LEAF``."""
    if value is None or (isinstance(value, bool | int | float | str) and not isinstance(value, enum.Enum)):
        return value
    if isinstance(value, spaces.Space):
        return {"$type": "space", "space": space_to_json(value)}
    if isinstance(value, np.ndarray):
        return {"$type": "ndarray", **_array_to_json(value)}
    if isinstance(value, np.generic):
        return {"$type": "npscalar", **_array_to_json(np.asarray(value))}
    if isinstance(value, th.Tensor):
        return {"$type": "tensor", **_array_to_json(value.detach().cpu().numpy())}
    if isinstance(value, type):
        name = _class_name(value)
        if name not in types:
            raise _NotDescribable(f"class {name} is not on the allow-list")
        return {"$type": "class", "name": name}
    return _NOT_A_LEAF


def _encode(value: Any, types: dict[str, type], instances: dict[str, type], depth: int = 0) -> Any:
    """JSON for ``value``, built from plain data and allow-listed classes only."""
    if depth > _MAX_DEPTH:
        raise _NotDescribable("nested too deeply")
    leaf = _encode_leaf(value, types)
    if leaf is not _NOT_A_LEAF:
        return leaf

    def enc(item: Any) -> Any:
        return _encode(item, types, instances, depth + 1)

    name = _class_name(type(value))
    allowed = name in instances
    if isinstance(value, enum.Enum) and allowed:
        return {"$type": "enum", "class": name, "value": enc(value.value)}
    if isinstance(value, tuple) and hasattr(value, "_fields") and allowed:
        return {"$type": "namedtuple", "class": name, "items": [enc(item) for item in value]}
    if type(value) is list:
        return [enc(item) for item in value]
    if type(value) is tuple:
        return {"$type": "tuple", "items": [enc(item) for item in value]}
    if type(value) is deque:
        return {"$type": "deque", "maxlen": value.maxlen, "items": [enc(item) for item in value]}
    if type(value) is dict and all(isinstance(key, str) for key in value):
        return {"$type": "dict", "items": {key: enc(item) for key, item in value.items()}}
    if allowed and not isinstance(value, enum.Enum | tuple):
        return {"$type": "object", "class": name, "state": {key: enc(item) for key, item in vars(value).items()}}
    raise _NotDescribable(f"{type(value).__module__}.{type(value).__qualname__} is not on the allow-list")


def _decode_leaf(kind: Any, data: dict[str, Any], where: str) -> Any:
    """The value of a tagged entry without children, or ``_NOT_A_LEAF``."""
    if kind == "space":
        return json_to_space(data["space"], where)
    if kind == "ndarray":
        return _array_from_json(data, where)
    if kind == "npscalar":
        return _array_from_json(data, where)[()]
    if kind == "tensor":
        return th.from_numpy(_array_from_json(data, where))
    if kind == "reset":
        return None
    if kind == "unsupported":
        raise UnsafeModelFileError(
            f"{where}: saved as a {data.get('type')}, which has no JSON form and would have to be unpickled. {_UNSAFE_HINT}"
        )
    return _NOT_A_LEAF


def _decode(data: Any, where: str, types: dict[str, type], instances: dict[str, type], depth: int = 0) -> Any:
    """Inverse of :func:`_encode`: rebuilds only plain data and allow-listed classes."""
    if depth > _MAX_DEPTH:
        raise UnsafeModelFileError(f"{where}: nested too deeply")

    def dec(item: Any, at: str) -> Any:
        return _decode(item, at, types, instances, depth + 1)

    if data is None or isinstance(data, bool | int | float | str):
        return data
    if isinstance(data, list):
        return [dec(item, f"{where}[{i}]") for i, item in enumerate(data)]
    if not isinstance(data, dict):
        raise UnsafeModelFileError(f"{where}: unexpected JSON value {type(data).__name__}")
    kind = data.get("$type")
    leaf = _decode_leaf(kind, data, where)
    if leaf is not _NOT_A_LEAF:
        return leaf
    if kind == "tuple":
        return tuple(dec(item, f"{where}[{i}]") for i, item in enumerate(data["items"]))
    if kind == "deque":
        return deque((dec(item, f"{where}[{i}]") for i, item in enumerate(data["items"])), maxlen=data.get("maxlen"))
    if kind == "dict":
        return {str(key): dec(item, f"{where}.{key}") for key, item in data["items"].items()}
    if kind == "class":
        name = str(data.get("name"))
        if name not in types:
            raise UnsafeModelFileError(f"{where}: class {name} is not on the allow-list. {_UNSAFE_HINT}")
        return types[name]
    if kind not in ("enum", "namedtuple", "object"):
        raise UnsafeModelFileError(f"{where}: unknown entry {kind!r}")
    return _decode_instance(kind, data, where, instances, dec)


def _decode_instance(
    kind: str, data: dict[str, Any], where: str, instances: dict[str, type], dec: Callable[[Any, str], Any]
) -> Any:
    """An instance of an allow-listed class (enum member, named tuple, or plain object)."""
    name = str(data.get("class"))
    if name not in instances:
        raise UnsafeModelFileError(f"{where}: class {name} is not on the allow-list. {_UNSAFE_HINT}")
    cls: Any = instances[name]
    if kind == "enum":
        return cls(dec(data["value"], f"{where}.value"))
    if kind == "namedtuple":
        return cls(*(dec(item, f"{where}[{i}]") for i, item in enumerate(data["items"])))
    # Rebuilt the way pickle rebuilds these plain classes: a bare instance, then its attributes.
    obj = cls.__new__(cls)
    obj.__dict__.update({str(key): dec(item, f"{where}.{key}") for key, item in data["state"].items()})
    return obj


# --------------------------------------------------------------------------------------------- zip access
def read_member(archive: zipfile.ZipFile, name: str, max_bytes: int, path: Any = "zip") -> bytes:
    """
    Read one member into memory, refusing it by its size before reading (and again while reading).

    :param archive: the open zip
    :param name: the member
    :param max_bytes: largest uncompressed size accepted
    :param path: the zip's name, for error messages
    :return: the member's bytes
    :raises UnsafeModelFileError: when the member is larger than ``max_bytes``
    """
    info = archive.getinfo(name)
    too_big = f"{path}: member {name!r} is larger than {max_bytes} bytes uncompressed; refusing to read it (zip bomb?)"
    if info.file_size > max_bytes:
        raise UnsafeModelFileError(f"{too_big} (declared {info.file_size} bytes)")
    chunks, total = [], 0
    with archive.open(info) as member:
        while chunk := member.read(2**20):
            total += len(chunk)
            if total > max_bytes:
                raise UnsafeModelFileError(too_big)
            chunks.append(chunk)
    return b"".join(chunks)


def _serialized_keys(data: dict[str, Any]) -> list[str]:
    return [key for key, item in data.items() if isinstance(item, dict) and ":serialized:" in item]


def describe_serialized(model: BaseAlgorithm, zip_path: str | Path) -> dict[str, Any]:
    """
    JSON descriptions of the attributes SB3 pickled into a zip just saved from ``model``.

    :param model: the model that was saved
    :param zip_path: the zip ``model.save`` wrote
    :return: ``{key: description}`` for the ``objects`` entry of the metadata member. A value with no JSON form is
        recorded as unsupported (loading then needs ``unsafe=True``), except run state, which loads as ``None``.
    """
    with zipfile.ZipFile(zip_path) as archive:
        data = json.loads(read_member(archive, "data", MAX_JSON_MEMBER_BYTES, zip_path))
    types, instances = _allowed_types(), _allowed_instances()
    objects: dict[str, Any] = {}
    for key in _serialized_keys(data):
        if key in ("observation_space", "action_space"):
            continue  # rebuilt from the metadata's own space entries
        try:
            objects[key] = _encode(model.__dict__[key], types, instances)
        except (_NotDescribable, KeyError) as err:
            if key in RUNTIME_STATE_KEYS:
                objects[key] = {"$type": "reset"}
                continue
            objects[key] = {"$type": "unsupported", "type": str(err)}
            warnings.warn(
                f"{type(model).__name__}.{key} ({err}) has no JSON form: loading {zip_path} will need unsafe=True",
                stacklevel=3,
            )
    return objects


def _trusted_objects(data: dict[str, Any], metadata: dict[str, Any], path: Any) -> dict[str, Any]:
    """``custom_objects`` for every serialized key of ``data``, rebuilt from the metadata member."""
    objects = metadata.get("objects")
    if not isinstance(objects, dict):
        objects = {}
    types, instances = _allowed_types(), _allowed_instances()
    custom: dict[str, Any] = {}
    for key in _serialized_keys(data):
        if key not in KNOWN_SERIALIZED_KEYS:
            raise UnsafeModelFileError(
                f"{path}: the zip's data holds a pickled entry {key!r} that no saved model of this package has; "
                f"it was not loaded. {_UNSAFE_HINT}"
            )
        if key in ("observation_space", "action_space"):
            if key not in metadata:
                raise UnsafeModelFileError(f"{path}: {METADATA_MEMBER} has no {key}. {_UNSAFE_HINT}")
            custom[key] = json_to_space(metadata[key], f"{path}: {key}")
        elif key in objects:
            custom[key] = _decode(objects[key], f"{path}: {key}", types, instances)
        elif key in RUNTIME_STATE_KEYS:
            custom[key] = None  # a zip saved before run state was described: rebuilt at the next learn()
        else:
            raise UnsafeModelFileError(
                f"{path}: the pickled entry {key!r} has no JSON description in {METADATA_MEMBER} (saved by an older "
                f"version, or edited); it was not loaded. {_UNSAFE_HINT}"
            )
    return custom


def load_zip_safely(
    path: str | Path,
    algo_class: type[BaseAlgorithm] | Callable[[dict[str, Any]], type[BaseAlgorithm]],
    env: Any = None,
    device: th.device | str = "auto",
    max_member_bytes: int = MAX_TENSOR_MEMBER_BYTES,
    **kwargs: Any,
) -> BaseAlgorithm:
    """
    Load a zip saved by :func:`sb3_marl.saving.save_model` without unpickling anything it contains.

    :param path: the zip
    :param algo_class: the algorithm class, or a function of the metadata member that returns it
    :param env: the env to attach (SB3's ``load``)
    :param device: torch device
    :param max_member_bytes: largest uncompressed ``.pth`` member accepted
    :param kwargs: SB3 ``load`` keyword arguments; ``custom_objects`` given here take precedence
    :return: the model, identical to what SB3's ``load`` returns for a zip free of payloads
    :raises UnsafeModelFileError: for a zip without the metadata member, an unknown pickled entry, a member above
        the size cap, or a tensor member holding other objects
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if METADATA_MEMBER not in names:
                raise UnsafeModelFileError(
                    f"{path} has no {METADATA_MEMBER} member (not saved by sb3_marl), so its pickled entries cannot "
                    f"be checked. {_UNSAFE_HINT}"
                )
            metadata = json.loads(read_member(archive, METADATA_MEMBER, MAX_JSON_MEMBER_BYTES, path))
            if not isinstance(metadata, dict):
                raise UnsafeModelFileError(f"{path}: {METADATA_MEMBER} is not a JSON object")
            if "data" not in names:
                raise UnsafeModelFileError(f"{path} has no data member: not an SB3 zip")
            data = json.loads(read_member(archive, "data", MAX_JSON_MEMBER_BYTES, path))
            if not isinstance(data, dict):
                raise UnsafeModelFileError(f"{path}: the data member is not a JSON object")
            tensors = {
                name: read_member(archive, name, max_member_bytes, path)
                for name in names
                if name.endswith(".pth") and not name.endswith("/")
            }
            version = read_member(archive, _VERSION_MEMBER, 64, path) if _VERSION_MEMBER in names else None
    except zipfile.BadZipFile as err:
        raise ValueError(f"{path} is not a valid zip file (truncated or interrupted write?): {err}") from err

    custom_objects = _trusted_objects(data, metadata, path)
    # Drop the payloads too, so that SB3 sees nothing it could unpickle even if a key were missed.
    clean = {key: (None if key in custom_objects else item) for key, item in data.items()}
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as copy:
        copy.writestr("data", json.dumps(clean))
        for name, content in tensors.items():
            copy.writestr(name, content)
        if version is not None:
            copy.writestr(_VERSION_MEMBER, version)
    buffer.seek(0)
    cls: type[BaseAlgorithm] = algo_class if isinstance(algo_class, type) else algo_class(metadata)
    custom_objects.update(kwargs.pop("custom_objects", None) or {})
    try:
        return cls.load(buffer, env=env, device=device, custom_objects=custom_objects, **kwargs)
    except pickle.UnpicklingError as err:
        raise UnsafeModelFileError(
            f"{path}: a tensor member ({', '.join(sorted(tensors))}) holds objects other than tensors and was refused "
            f"by torch.load(weights_only=True): {str(err).splitlines()[0]}. {_UNSAFE_HINT}"
        ) from err
