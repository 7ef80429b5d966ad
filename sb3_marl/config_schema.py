"""
The schema of one hyperparameter block: its keys are checked against the ``__init__`` signature of the algorithm
class, and its values by type (:mod:`sb3_marl.config_values`).

Hyperparameters are data. rl-zoo3's ``ExperimentManager._preprocess_hyperparams`` ``eval``s a string given for
``policy_kwargs``, ``replay_buffer_class``, ``replay_buffer_kwargs``, ``monitor_kwargs`` or ``normalize``, and imports
the module of a dotted ``policy`` and of every ``env_wrapper``, ``vec_env_wrapper`` and ``callback``. Here every
dict-typed parameter is a mapping (or rl-zoo3's ``"dict(...)"`` string, read without ``eval``), ``policy`` is one of
the algorithm's own ``policy_aliases``, ``*_class`` parameters and Python objects cannot be set, and the wrapper and
callback keys are refused: no string of a config reaches ``eval`` or an import.
"""

from __future__ import annotations

import collections.abc
import copy
import difflib
import inspect
import re
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stable_baselines3.common.utils import LinearSchedule

from sb3_marl.config_values import (
    ACTIVATIONS,
    OPTIMIZERS,
    ConfigError,
    as_bool,
    as_float,
    as_int,
    check_mapping,
    check_normalize,
    check_plain,
    choice,
    coerce_mapping,
    coerce_policy_kwargs,
    coerce_schedule,
    coerce_train_freq,
)

__all__ = ["EXCLUDED_PARAMS", "META_KEYS", "Schema", "check_overrides", "schema_for", "select_block", "validate_block"]

#: ``__init__`` parameters that the command line sets, not a config.
EXCLUDED_PARAMS = frozenset({"self", "env", "_init_setup_model", "seed", "device", "verbose", "tensorboard_log"})
# rl-zoo3 imports the classes these keys name.
_UNSUPPORTED = frozenset({"callback", "env_wrapper", "vec_env_wrapper"})
_SCHEDULE_KEYS = frozenset({"learning_rate", "clip_range", "clip_range_vf"})
_OBJECT_PARAMS = frozenset(
    {"action_noise", "actor_terms"}
)  # and every ``*_class`` parameter (actor_terms: team keys build them)
# Used when no algo class is given: types of common SB3 parameters.
_COMMON_TYPES: dict[str, type] = {
    **dict.fromkeys("n_steps batch_size n_epochs buffer_size learning_starts gradient_steps".split(), int),
    **dict.fromkeys("gamma gae_lambda vf_coef max_grad_norm tau exploration_fraction exploration_final_eps".split(), float),
    **dict.fromkeys("normalize_advantage use_sde optimize_memory_usage".split(), bool),
}
_META: dict[str, Callable[[Any, str], Any]] = {
    "n_timesteps": lambda value, where: as_int(value, where, minimum=1),
    "n_envs": lambda value, where: as_int(value, where, minimum=1),
    "frame_stack": lambda value, where: as_int(value, where, minimum=1),
    "num_cpus": lambda value, where: as_int(value, where, minimum=0),
    "policy": lambda value, where: value,  # checked against the algorithm's policy names in coerce_value
    "normalize": check_normalize,
    "env_kwargs": check_mapping,
    "noise_type": choice("normal", "ornstein-uhlenbeck"),
    "noise_std": as_float,
    "pad_observations": as_bool,
    "agent_indicator": choice(None, "id", "type"),
    "agent_death": choice("error", "mask"),
}
_SCALAR_CHECKS: dict[type | None, Callable[[Any, str], Any]] = {bool: as_bool, int: as_int, float: as_float}
#: Keys handled by the training script rather than passed to the algorithm (``policy`` is passed on too).
META_KEYS = frozenset(_META)


@dataclass(frozen=True)
class Schema:
    """
    What a block of one algorithm may hold.

    :param params: the ``__init__`` parameters that a config may set (None: any key, typed by name)
    :param policies: the algorithm's policy names (``policy_aliases``; None: any plain name)
    """

    params: dict[str, inspect.Parameter] | None = None
    policies: frozenset[str] | None = None


def schema_for(algo_class: type | None) -> Schema:
    """:return: the schema of ``algo_class``'s blocks (any key when None)"""
    if algo_class is None:
        return Schema()
    try:
        signature = inspect.signature(algo_class, eval_str=True)
    except (NameError, SyntaxError, TypeError):
        signature = inspect.signature(algo_class)
    skip = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    params = {name: p for name, p in signature.parameters.items() if name not in EXCLUDED_PARAMS and p.kind not in skip}
    aliases = getattr(algo_class, "policy_aliases", None)
    return Schema(params, frozenset(aliases) if isinstance(aliases, dict) else None)


def _scalar_type(param: inspect.Parameter) -> tuple[type | None, bool]:
    """Scalar type (bool/int/float) of an ``__init__`` parameter, from its annotation or its default, and nullability."""
    scalars = (bool, int, float)
    annotation, nullable = param.annotation, param.default is None
    if annotation in scalars:
        return annotation, nullable
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        if len(args) == 1 and args[0] in scalars:
            return args[0], True
    if type(param.default) in scalars:
        return type(param.default), nullable
    return None, nullable


def _is_mapping(key: str, param: inspect.Parameter | None) -> bool:
    """A dict-typed parameter: annotated ``dict[...]`` (``| None``), or named ``*_kwargs`` (rl-zoo3 ``eval``s those)."""
    if key.endswith("_kwargs"):
        return True
    if param is None:
        return False
    annotation = param.annotation
    options = typing.get_args(annotation) if typing.get_origin(annotation) in (typing.Union, types.UnionType) else ()
    for option in options or (annotation,):
        if option is dict or typing.get_origin(option) in (dict, collections.abc.Mapping):
            return True
    return False


def _policy(value: Any, where: str, policies: frozenset[str] | None) -> str:
    if policies is not None and value in policies:
        return str(value)
    if policies is None and isinstance(value, str) and value.isidentifier():
        return value
    expected = f"one of {sorted(policies)}" if policies is not None else "a policy name such as 'MlpPolicy'"
    raise ConfigError(f"{where}: expected {expected}, got {value!r} (custom policy classes cannot be named in a config)")


def coerce_value(key: str, value: Any, where: str, schema: Schema) -> Any:
    """
    :param key: a key of a block
    :param value: its value
    :param where: start of the error message
    :param schema: the algorithm's schema
    :return: the plain-data value (numbers coerced, ``"dict(...)"`` strings read)
    :raises ConfigError: starting with ``where``
    """
    if key in _UNSUPPORTED:
        raise ConfigError(
            f"{where}: {key!r} is not supported in multi-agent configs (it names a class to import; remove the key)"
        )
    if key == "policy":
        return _policy(value, where, schema.policies)
    if key in _META:
        return _META[key](value, where)
    param = schema.params.get(key) if schema.params is not None else None
    scalar, nullable = _scalar_type(param) if param is not None else (_COMMON_TYPES.get(key), True)
    if key in _SCHEDULE_KEYS:
        return coerce_schedule(value, where, nullable)
    if key == "train_freq":
        return coerce_train_freq(value, where)
    if key == "policy_kwargs":
        return coerce_policy_kwargs(value, where)
    if key in _OBJECT_PARAMS or key.endswith("_class"):
        if value is not None:
            raise ConfigError(f"{where}: {key!r} holds a Python object and cannot be set from a config file")
        return None
    if _is_mapping(key, param):
        return coerce_mapping(value, where, nullable=nullable or param is None)
    if value is None and nullable:
        return None
    return _SCALAR_CHECKS.get(scalar, check_plain)(value, where)


def _unknown_key(key: str, prefix: str, algo: str, schema: Schema) -> ConfigError:
    if key in EXCLUDED_PARAMS:
        return ConfigError(f"{prefix}: {key!r} cannot be set as a hyperparameter of {algo} (use the command line)")
    valid = sorted(set(schema.params or ()) | set(_META))
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f"did you mean {close[0]!r}?" if close else f"valid keys are: {', '.join(valid)}"
    return ConfigError(f"{prefix}: unknown hyperparameter {key!r} for {algo}; {hint}")


def _checked(block: dict[Any, Any], prefix: str, algo: str, schema: Schema) -> dict[str, Any]:
    """:return: the block's values as plain data, each key checked"""
    plain: dict[str, Any] = {}
    for key, value in block.items():
        if not isinstance(key, str):
            raise ConfigError(f"{prefix}: hyperparameter names must be strings, got {key!r}")
        if schema.params is not None and key not in schema.params and key not in _META and key not in _UNSUPPORTED:
            raise _unknown_key(key, prefix, algo, schema)
        plain[key] = coerce_value(key, value, f"{prefix}, key {key!r}", schema)
    return plain


def _convert(key: str, value: Any) -> Any:
    """Turn a plain-data value into what the algorithm expects (schedules, tuples, torch classes)."""
    value = copy.deepcopy(value)
    if key in _SCHEDULE_KEYS and isinstance(value, str):
        return LinearSchedule(start=float(value[4:]), end=0.0, end_fraction=1.0)
    if key == "train_freq" and isinstance(value, list):
        return tuple(value)
    if key == "policy_kwargs" and isinstance(value, dict):
        if "activation_fn" in value:
            value["activation_fn"] = ACTIVATIONS[value["activation_fn"]]
        if "optimizer_class" in value:
            value["optimizer_class"] = OPTIMIZERS[value["optimizer_class"]]
    return value


def validate_block(
    block: Any, path: Path, algo: str, name: str, schema: Schema, require_timesteps: bool = True
) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    :param block: one block of a file
    :param path: the file (start of the error messages)
    :param algo: the algorithm's name (error messages)
    :param name: the block's name (env id or ``default``)
    :param schema: the algorithm's schema
    :param require_timesteps: the block must set ``n_timesteps``
    :return: ``(hyperparams, saved)``: typed values, and their sorted plain-data copy
    :raises ConfigError: naming the file, the block and the key
    """
    prefix = f"{path}: block {name!r}"
    if not isinstance(block, dict):
        raise ConfigError(f"{prefix}: expected a mapping of hyperparameters, got {block!r}")
    plain = _checked(block, prefix, algo, schema)
    if require_timesteps and "n_timesteps" not in plain:
        raise ConfigError(f"{prefix}: missing required key 'n_timesteps'")
    saved = {key: plain[key] for key in sorted(plain)}
    return {key: _convert(key, value) for key, value in saved.items()}, saved


def check_overrides(overrides: Any, source: str, algo: str, algo_class: type | None = None) -> dict[str, Any]:
    """
    Check values that replace a block's (``-params``, a study's trial, ``hyperparams`` of a run's ``args.yml``) on
    their own, so that a mistake is blamed on them rather than on the config file.

    :param overrides: ``key -> value``
    :param source: where they come from, the start of the error message (``-params``...)
    :param algo: the algorithm's name (error messages)
    :param algo_class: its class (any key when None)
    :return: their plain-data values
    :raises ConfigError: starting with ``source``
    """
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: expected a mapping of hyperparameters, got {overrides!r}")
    return _checked(overrides, source, algo, schema_for(algo_class))


def _env_key(env_id: str) -> str:
    """PettingZoo's spelling of an id: ``mpe2/simple_spread_v3`` and ``mpe2/simple_spread-v3`` are the same env."""
    return re.sub(r"_v(\d+)$", r"-v\1", env_id)


def select_block(data: dict[str, Any], path: Path, env_id: str) -> str:
    """:return: the name of ``env_id``'s block in a file's ``data`` (either spelling of the id), else ``default``"""
    found = [key for key in data if key == env_id or _env_key(key) == _env_key(env_id)]
    if found:
        return found[0]
    if "default" in data:
        return "default"
    close = difflib.get_close_matches(env_id, list(data), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ConfigError(f"{path}: no entry for env id {env_id!r} and no 'default' block in file {path}{hint}")
