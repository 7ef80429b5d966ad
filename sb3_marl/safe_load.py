"""
Loading saved zips as data: nothing they contain is unpickled, imported or used to choose where files go.

SB3 stores every attribute that is not plain JSON (spaces, schedules, the policy class, buffer classes, the last
observation, ...) as a base64 cloudpickle blob in the zip's ``data`` member, and ``Algo.load`` unpickles each one, so
a zip from someone else can run any code (RELIABILITY.md section 3; SB3#2281). ``custom_objects`` keeps SB3 from
unpickling the keys it names, but not an extra key an attacker adds; and SB3 copies every plain key of ``data`` onto
the model, building an env from ``data["env"]`` (``gymnasium.make("mod:X")`` imports ``mod``).

So the package records, at save time, a JSON description of every serialized attribute in the zip's
``sb3_marl.json`` member (:func:`describe_serialized`). At load time :func:`load_zip_safely` opens the zip itself
and, before SB3 builds anything:

- refuses member names that are paths out of the zip, a member above its size cap and members whose sizes add up
  to more than the budget (:mod:`sb3_marl.safe_load_zip`), reading nothing but ``data``, the metadata and the
  ``.pth`` tensors, in memory, never extracted;
- checks every metadata field against an allow-list (:mod:`sb3_marl.safe_load_metadata`);
- rebuilds each serialized key from that JSON using only allow-listed classes (:mod:`sb3_marl.safe_load_codec`),
  refusing a serialized key it does not know, or a zip without the metadata member;
- accepts only the keys the algorithm's ``save`` writes, so ``env`` and the like are refused by name, and checks the
  network and buffer sizes the entries imply against the tensors the zip holds (:mod:`sb3_marl.safe_load_data`).

The model is then built by SB3's own steps (:mod:`sb3_marl.safe_load_build`) from the checked entries, with every
serialized key replaced by its rebuilt value (a payload is never unpickled), and the tensors that
``th.load(..., weights_only=True)`` read from each ``.pth`` member, held once as bytes.
"""

from __future__ import annotations

import io
import pickle
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import get_device

from sb3_marl.safe_load_build import build_model
from sb3_marl.safe_load_codec import (
    UNSAFE_HINT,
    NotDescribable,
    UnsafeModelFileError,
    decode,
    encode,
    json_to_space,
    space_to_json,
)
from sb3_marl.safe_load_compat import upgrade_saved_data
from sb3_marl.safe_load_data import check_data, check_sizes, check_tensor_names
from sb3_marl.safe_load_metadata import METADATA_MEMBER, check_metadata
from sb3_marl.safe_load_zip import (
    MAX_JSON_MEMBER_BYTES,
    MAX_TENSOR_MEMBER_BYTES,
    MAX_TOTAL_BYTES,
    BrokenModelFileError,
    check_budget,
    check_member_names,
    check_torch_members,
    open_zip,
    read_json,
    read_member,
)

__all__ = [
    "MAX_JSON_MEMBER_BYTES",
    "MAX_TENSOR_MEMBER_BYTES",
    "MAX_TOTAL_BYTES",
    "METADATA_MEMBER",
    "BrokenModelFileError",
    "UnsafeModelFileError",
    "describe_serialized",
    "json_to_space",
    "load_zip_safely",
    "read_checked_metadata",
    "read_member",
    "space_to_json",
]

_UNSAFE_HINT = UNSAFE_HINT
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
#: What building the model raises when the checked entries and tensors still do not make it (tensors of other shapes
#: or names, a value of the wrong type): the file is broken, not the caller's code.
_BUILD_ERRORS = (RuntimeError, TypeError, KeyError, AttributeError, IndexError, AssertionError, MemoryError)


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
    with open_zip(zip_path) as archive:
        data = read_json(archive, "data", MAX_JSON_MEMBER_BYTES, zip_path)
    objects: dict[str, Any] = {}
    for key in _serialized_keys(data):
        if key in ("observation_space", "action_space"):
            continue  # rebuilt from the metadata's own space entries
        try:
            objects[key] = encode(model.__dict__[key])
        except (NotDescribable, KeyError) as err:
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
    objects = metadata.get("objects") or {}
    custom: dict[str, Any] = {}
    for key in _serialized_keys(data):
        if key not in KNOWN_SERIALIZED_KEYS:
            raise UnsafeModelFileError(
                f"{path}: the zip's data holds a pickled entry {key!r} that no saved model of this package has; "
                f"it was not loaded. {UNSAFE_HINT}"
            )
        if key in ("observation_space", "action_space"):
            custom[key] = json_to_space(metadata[key], f"{path}: {key}")
        elif key in objects:
            custom[key] = decode(objects[key], f"{path}: {key}")
        elif key in RUNTIME_STATE_KEYS:
            custom[key] = None  # a zip saved before run state was described: rebuilt at the next learn()
        else:
            raise UnsafeModelFileError(
                f"{path}: the pickled entry {key!r} has no JSON description in {METADATA_MEMBER} (saved by an older "
                f"version, or edited); it was not loaded. {UNSAFE_HINT}"
            )
    return custom


def _read_tensors(
    archive: Any, names: list[str], caps: dict[str, int], path: Any, device: th.device
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """
    The ``.pth`` members with ``th.load(weights_only=True)``, one at a time: each is held as bytes (which ``th.load``
    reads in place) until its tensors are built.

    :return: state dicts by name (``policy``, ``policy.optimizer``, ...) and the content of ``pytorch_variables.pth``
    """
    params: dict[str, Any] = {}
    variables: dict[str, Any] | None = None
    for name in names:
        raw = read_member(archive, name, caps[name], path)
        try:
            loaded = th.load(io.BytesIO(raw), map_location=device, weights_only=True)
        except pickle.UnpicklingError as err:
            raise UnsafeModelFileError(
                f"{path}: tensor member {name!r} holds objects other than tensors and was refused by "
                f"torch.load(weights_only=True): {str(err).splitlines()[0]}. {UNSAFE_HINT}"
            ) from err
        except RuntimeError as err:
            raise BrokenModelFileError(f"{path}: tensor member {name!r} is not a readable torch file ({err})") from err
        del raw
        if name == "pytorch_variables.pth":
            variables = loaded
        else:
            params[name.removesuffix(".pth")] = loaded
    return params, variables


def read_checked_metadata(path: str | Path) -> dict[str, Any] | None:
    """
    :param path: a zip
    :return: its metadata member, checked against the allow-list, or ``None`` for a zip saved by plain SB3
    :raises BrokenModelFileError: for a file that is not a zip, or a truncated or corrupted one
    :raises UnsafeModelFileError: for a member name out of the zip, an oversized member, or a field not allowed
    """
    with open_zip(path) as archive:
        if METADATA_MEMBER not in check_member_names(archive, path):
            return None
        return check_metadata(read_json(archive, METADATA_MEMBER, MAX_JSON_MEMBER_BYTES, path), path)


def load_zip_safely(
    path: str | Path,
    algo_class: type[BaseAlgorithm] | Callable[[dict[str, Any]], type[BaseAlgorithm]],
    env: Any = None,
    device: th.device | str = "auto",
    max_member_bytes: int = MAX_TENSOR_MEMBER_BYTES,
    max_total_bytes: int = MAX_TOTAL_BYTES,
    **kwargs: Any,
) -> BaseAlgorithm:
    """
    Load a zip saved by :func:`sb3_marl.saving.save_model` without unpickling anything it contains.

    :param path: the zip
    :param algo_class: the algorithm class, or a function of the metadata member that returns it
    :param env: the env to attach (SB3's ``load``)
    :param device: torch device
    :param max_member_bytes: largest uncompressed ``.pth`` member accepted
    :param max_total_bytes: largest sum of the uncompressed sizes of the members read
    :param kwargs: SB3 ``load`` keyword arguments; ``custom_objects`` given here take precedence
    :return: the model, identical to what SB3's ``load`` returns for a zip free of payloads
    :raises UnsafeModelFileError: for a zip without the metadata member, an unknown pickled entry, a key the
        algorithm never saves, metadata outside the allow-list, a member or network above the size budget, or a
        tensor member holding other objects
    :raises BrokenModelFileError: for a file that is not a zip, a truncated or corrupted zip, or tensors that do not
        make the model
    """
    path = Path(path)
    with open_zip(path) as archive:
        names = check_member_names(archive, path)
        if METADATA_MEMBER not in names:
            raise UnsafeModelFileError(
                f"{path} has no {METADATA_MEMBER} member (not saved by sb3_marl), so its pickled entries cannot "
                f"be checked. {UNSAFE_HINT}"
            )
        if "data" not in names:
            raise BrokenModelFileError(f"{path} has no data member: not a zip saved by SB3")
        caps = {METADATA_MEMBER: MAX_JSON_MEMBER_BYTES, "data": MAX_JSON_MEMBER_BYTES}
        caps.update({name: max_member_bytes for name in names if name.endswith(".pth")})
        check_budget(archive, caps, path, max_total_bytes)
        metadata = check_metadata(read_json(archive, METADATA_MEMBER, MAX_JSON_MEMBER_BYTES, path), path)
        cls: type[BaseAlgorithm] = algo_class if isinstance(algo_class, type) else algo_class(metadata)
        tensors = check_tensor_names(cls, names, path)
        check_torch_members(archive, tensors, path)
        data = read_json(archive, "data", MAX_JSON_MEMBER_BYTES, path)
        custom_objects = _trusted_objects(data, metadata, path)
        data = upgrade_saved_data(cls, data)  # zips of earlier versions
        clean = check_data(cls, data, set(custom_objects), path)
        sizes = {name: archive.getinfo(name).file_size for name in tensors}
        check_sizes(clean, custom_objects, sizes, path, getattr(env, "num_envs", None))
        params, variables = _read_tensors(archive, tensors, caps, path, get_device(device))
    entries = {**clean, **custom_objects}  # the payloads never reach SB3: their keys hold the rebuilt values
    entries.update({key: value for key, value in (kwargs.pop("custom_objects", None) or {}).items() if key in entries})
    kwargs.pop("print_system_info", None)  # system_info.txt is not read
    try:
        return build_model(cls, entries, params, variables, env=env, device=device, source=path, **kwargs)
    except _BUILD_ERRORS as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise BrokenModelFileError(
            f"{path}: its data and tensors do not make a {cls.__name__} ({type(err).__name__}: {first[:300]}): "
            "a corrupted or edited zip? Save or fetch it again"
        ) from err
