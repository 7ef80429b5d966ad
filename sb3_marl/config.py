"""Safe loader and schema for rl-zoo style hyperparameter files (``zoo_configs/<algo>.yml``).

Files are read with a ``yaml.SafeLoader`` subclass and checked against the ``__init__`` signature of the algorithm
class. Nothing is evaluated or imported: activation functions and optimizers come from allow-lists.
"""

from __future__ import annotations

import copy
import difflib
import inspect
import re
import types
import typing
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml
from stable_baselines3.common.utils import LinearSchedule

__all__ = [
    "META_KEYS",
    "ConfigError",
    "TeamsConfig",
    "check_batch_size",
    "load_hyperparams",
    "load_team_hyperparams",
    "validate_file",
    "validate_teams_file",
]


class ConfigError(ValueError):
    """Invalid hyperparameter file. The message starts with the path of the file."""


# YAML 1.1 needs a dot in floats, so ``3e-4`` or ``1e6`` would be strings: accept the exponent form too.
_EXP_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _ConfigLoader(yaml.SafeLoader):
    """Safe loader that reads ``1e6`` as a float and refuses duplicate keys."""

    filename = "<config>"

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ConfigError(f"{self.filename}: duplicate key {key!r} at line {line} (first defined at line {seen[key]})")
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


_ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, list("-+.0123456789"))

_EXCLUDED_PARAMS = frozenset({"self", "env", "_init_setup_model", "seed", "device", "verbose", "tensorboard_log"})
_UNSUPPORTED = frozenset({"callback", "env_wrapper", "vec_env_wrapper"})
_SCHEDULE_KEYS = frozenset({"learning_rate", "clip_range", "clip_range_vf"})
_OBJECT_PARAMS = frozenset({"action_noise"})  # and every ``*_class`` parameter
_NORMALIZE_BOOLS = frozenset({"norm_obs", "norm_reward"})
_NORMALIZE_FLOATS = frozenset({"clip_obs", "clip_reward", "gamma", "epsilon"})
# Used when no algo class is given: types of common SB3 parameters.
_COMMON_TYPES: dict[str, type] = {
    **dict.fromkeys("n_steps batch_size n_epochs buffer_size learning_starts gradient_steps".split(), int),
    **dict.fromkeys("gamma gae_lambda vf_coef max_grad_norm tau exploration_fraction exploration_final_eps".split(), float),
    **dict.fromkeys("normalize_advantage use_sde optimize_memory_usage".split(), bool),
}


def _named(module: types.ModuleType, names: str, prefixes: tuple[str, ...]) -> dict[str, type]:
    return {prefix + name: getattr(module, name) for name in names.split() for prefix in prefixes}


_ACTIVATIONS = _named(torch.nn, "ReLU Tanh ELU LeakyReLU GELU SiLU", ("", "nn.", "torch.nn."))
_OPTIMIZERS = _named(torch.optim, "Adam AdamW RMSprop SGD", ("", "optim.", "torch.optim."))


def _to_number(value: Any) -> int | float | None:
    """Return ``value`` as a number if it is one (or a numeric string), else ``None``. Booleans are not numbers."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return value
    if isinstance(value, str):
        for kind in (int, float):
            try:
                return kind(value.strip())
            except ValueError:
                pass
    return None


def _as_int(value: Any, where: str, minimum: int | None = None) -> int:
    number = _to_number(value)
    if isinstance(number, float) and number.is_integer():
        number = int(number)
    if not isinstance(number, int):
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if minimum is not None and number < minimum:
        raise ConfigError(f"{where}: must be >= {minimum}, got {number}")
    return number


def _as_float(value: Any, where: str) -> float:
    number = _to_number(value)
    if number is None:
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(number)


def _rule(test: Callable[[Any], bool], expected: str) -> Callable[[Any, str], Any]:
    """Checker that returns the value unchanged if ``test(value)`` holds, else raises a :class:`ConfigError`."""

    def check(value: Any, where: str) -> Any:
        if not test(value):
            raise ConfigError(f"{where}: expected {expected}, got {value!r}")
        return value

    return check


def _choice(*options: str | None) -> Callable[[Any, str], Any]:
    return _rule(lambda value: value in options, f"one of {', '.join(map(repr, options))}")


_as_bool = _rule(lambda value: isinstance(value, bool), "true or false (unquoted)")
_as_str = _rule(lambda value: isinstance(value, str), "a string")


def _check_plain(value: Any, where: str, depth: int = 0) -> Any:
    """Copy of ``value`` made of plain YAML data only (str, int, float, bool, None, list, dict with str keys)."""
    if depth > 50:
        raise ConfigError(f"{where}: value is nested too deeply (recursive alias?)")
    if value is None or isinstance(value, str | bool | int | float):
        return value
    if isinstance(value, list):
        return [_check_plain(item, f"{where}[{i}]", depth + 1) for i, item in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(key, str) for key in value):
            raise ConfigError(f"{where}: mapping keys must be strings")
        return {key: _check_plain(item, f"{where}.{key}", depth + 1) for key, item in value.items()}
    raise ConfigError(f"{where}: unsupported value of type {type(value).__name__} (use plain YAML data)")


def _check_mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a mapping, got {value!r}")
    return _check_plain(value, where)


def _check_normalize(value: Any, where: str) -> bool | dict[str, Any]:
    if isinstance(value, bool):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected true/false or a mapping, got {value!r} (a string would have to be evaluated)")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if key in _NORMALIZE_BOOLS:
            out[key] = _as_bool(item, f"{where}.{key}")
        elif key in _NORMALIZE_FLOATS:
            out[key] = _as_float(item, f"{where}.{key}")
        else:
            raise ConfigError(f"{where}: unknown option {key!r}, expected {sorted(_NORMALIZE_BOOLS | _NORMALIZE_FLOATS)}")
    return out


_META: dict[str, Callable[[Any, str], Any]] = {
    "n_timesteps": lambda value, where: _as_int(value, where, minimum=1),
    "n_envs": lambda value, where: _as_int(value, where, minimum=1),
    "frame_stack": lambda value, where: _as_int(value, where, minimum=1),
    "num_cpus": lambda value, where: _as_int(value, where, minimum=0),
    "policy": _as_str,
    "normalize": _check_normalize,
    "env_kwargs": _check_mapping,
    "noise_type": _choice("normal", "ornstein-uhlenbeck"),
    "noise_std": _as_float,
    "pad_observations": _as_bool,
    "agent_indicator": _choice(None, "id", "type"),
    "agent_death": _choice("error", "mask"),
}
_SCALAR_CHECKS: dict[type | None, Callable[[Any, str], Any]] = {bool: _as_bool, int: _as_int, float: _as_float}
#: Keys handled by the training script rather than passed to the algorithm (``policy`` is passed on too).
META_KEYS = frozenset(_META)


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


def _algo_params(algo_class: type | None) -> dict[str, inspect.Parameter] | None:
    if algo_class is None:
        return None
    try:
        signature = inspect.signature(algo_class, eval_str=True)
    except (NameError, SyntaxError, TypeError):
        signature = inspect.signature(algo_class)
    skip = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return {name: p for name, p in signature.parameters.items() if name not in _EXCLUDED_PARAMS and p.kind not in skip}


def _coerce_schedule(value: Any, where: str, nullable: bool) -> float | str | None:
    if value is None and nullable:
        return None
    if isinstance(value, str) and value.strip().startswith("lin_"):
        if _to_number(value.strip()[4:]) is None:
            raise ConfigError(f"{where}: bad linear schedule {value!r}, expected 'lin_<float>' such as 'lin_3e-4'")
        return value.strip()
    number = _to_number(value)
    if number is None:
        raise ConfigError(f"{where}: expected a number or a linear schedule 'lin_<float>', got {value!r}")
    return float(number)


def _coerce_train_freq(value: Any, where: str) -> int | list[Any]:
    if isinstance(value, list):
        if len(value) != 2 or value[1] not in ("step", "episode"):
            raise ConfigError(f"{where}: expected an integer or [<int>, 'step' | 'episode'], got {value!r}")
        return [_as_int(value[0], where, minimum=1), value[1]]
    return _as_int(value, where, minimum=1)


def _allowed_name(value: Any, allowed: Collection[str], where: str) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ConfigError(f"{where}: {value!r} is not allowed, expected one of {sorted(allowed)}")
    return value


def _coerce_net_arch(value: Any, where: str) -> list[int] | dict[str, list[int]]:
    def layers(item: Any, at: str) -> list[int]:
        if not isinstance(item, list):
            raise ConfigError(f"{at}: expected a list of layer sizes, got {item!r}")
        return [_as_int(size, at, minimum=1) for size in item]

    if isinstance(value, dict):
        if not value or not set(value) <= {"pi", "vf", "qf"}:
            raise ConfigError(f"{where}: a net_arch mapping needs keys among 'pi', 'vf', 'qf', got {sorted(map(str, value))}")
        return {key: layers(item, f"{where}.{key}") for key, item in value.items()}
    return layers(value, where)


def _coerce_policy_kwargs(value: Any, where: str) -> dict[str, Any] | None:
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: must be a mapping like {{net_arch: [64]}}, got {value!r} (a string would be evaluated)")
    out: dict[str, Any] = {}
    for key, item in value.items():
        at = f"{where}.{key}"
        if key == "activation_fn":
            out[key] = _allowed_name(item, _ACTIVATIONS, at)
        elif key == "optimizer_class":
            out[key] = _allowed_name(item, _OPTIMIZERS, at)
        elif key == "net_arch":
            out[key] = _coerce_net_arch(item, at)
        elif isinstance(key, str) and key.endswith("_class"):
            raise ConfigError(f"{at}: class-valued options cannot be set from a config file")
        else:
            out[key] = _check_plain({key: item}, where)[key]
    return out


def _coerce_value(key: str, value: Any, where: str, params: dict[str, inspect.Parameter] | None) -> Any:
    """Check one ``key: value`` of a block and return its plain-data value (numbers coerced)."""
    if key in _UNSUPPORTED:
        raise ConfigError(f"{where}: {key!r} is not supported in multi-agent configs")
    if key in _META:
        return _META[key](value, where)
    param = params.get(key) if params is not None else None
    scalar, nullable = _scalar_type(param) if param is not None else (_COMMON_TYPES.get(key), True)
    if key in _SCHEDULE_KEYS:
        return _coerce_schedule(value, where, nullable)
    if key == "train_freq":
        return _coerce_train_freq(value, where)
    if key == "policy_kwargs":
        return _coerce_policy_kwargs(value, where)
    if key in _OBJECT_PARAMS or key.endswith("_class"):
        if value is not None:
            raise ConfigError(f"{where}: {key!r} holds a Python object and cannot be set from a config file")
        return None
    if value is None and nullable:
        return None
    return _SCALAR_CHECKS.get(scalar, _check_plain)(value, where)


def _unknown_key(key: str, prefix: str, algo: str, params: dict[str, inspect.Parameter]) -> ConfigError:
    if key in _EXCLUDED_PARAMS:
        return ConfigError(f"{prefix}: {key!r} cannot be set in a config file for {algo} (use the command line)")
    valid = sorted(set(params) | set(_META))
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f"did you mean {close[0]!r}?" if close else f"valid keys are: {', '.join(valid)}"
    return ConfigError(f"{prefix}: unknown hyperparameter {key!r} for {algo}; {hint}")


def _convert(key: str, value: Any) -> Any:
    """Turn a plain-data value into what the algorithm expects (schedules, tuples, torch classes)."""
    value = copy.deepcopy(value)
    if key in _SCHEDULE_KEYS and isinstance(value, str):
        return LinearSchedule(start=float(value[4:]), end=0.0, end_fraction=1.0)
    if key == "train_freq" and isinstance(value, list):
        return tuple(value)
    if key == "policy_kwargs" and isinstance(value, dict):
        if "activation_fn" in value:
            value["activation_fn"] = _ACTIVATIONS[value["activation_fn"]]
        if "optimizer_class" in value:
            value["optimizer_class"] = _OPTIMIZERS[value["optimizer_class"]]
    return value


def _validate_block(
    block: Any,
    path: Path,
    algo: str,
    name: str,
    params: dict[str, inspect.Parameter] | None,
    require_timesteps: bool = True,
) -> tuple[dict[str, Any], dict[str, Any]]:
    prefix = f"{path}: block {name!r}"
    if not isinstance(block, dict):
        raise ConfigError(f"{prefix}: expected a mapping of hyperparameters, got {block!r}")
    plain: dict[str, Any] = {}
    for key, value in block.items():
        if not isinstance(key, str):
            raise ConfigError(f"{prefix}: hyperparameter names must be strings, got {key!r}")
        if params is not None and key not in params and key not in _META and key not in _UNSUPPORTED:
            raise _unknown_key(key, prefix, algo, params)
        plain[key] = _coerce_value(key, value, f"{prefix}, key {key!r}", params)
    if require_timesteps and "n_timesteps" not in plain:
        raise ConfigError(f"{prefix}: missing required key 'n_timesteps'")
    saved = {key: plain[key] for key in sorted(plain)}
    return {key: _convert(key, value) for key, value in saved.items()}, saved


def _read_file(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file: {exc}") from exc
    loader = _ConfigLoader(text)
    loader.filename = str(path)
    try:
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid or unsafe YAML: {exc}") from exc
    finally:
        loader.dispose()
    if not isinstance(data, dict) or not all(isinstance(key, str) for key in data):
        raise ConfigError(f"{path}: expected a mapping from env ids (or 'default') to hyperparameter blocks")
    return data


def _env_key(env_id: str) -> str:
    """PettingZoo's spelling of an id: ``mpe2/simple_spread_v3`` and ``mpe2/simple_spread-v3`` are the same env."""
    return re.sub(r"_v(\d+)$", r"-v\1", env_id)


def load_hyperparams(
    path: str | Path,
    algo: str,
    env_id: str,
    *,
    algo_class: type | None = None,
    overrides: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    Load the hyperparameters of ``env_id`` (or the ``default`` block) from an rl-zoo style YAML file.

    :param path: path of the YAML file, e.g. ``zoo_configs/ppo.yml``
    :param algo: algorithm name, used in error messages
    :param env_id: env id whose block is wanted; the ``default`` block is used when it is missing
    :param algo_class: algorithm class whose ``__init__`` parameters are the allowed keys (any key if ``None``)
    :param overrides: values replacing the block's (``-params`` / ``--env-kwargs``), checked like the file's
    :return: ``(hyperparams, saved_hyperparams)``: typed values ready to use (schedules, torch classes, tuples)
        and a sorted plain-data copy that can be written back with ``yaml.safe_dump``
    :raises ConfigError: if the file or the block is invalid
    """
    path = Path(path)
    data = _read_file(path)
    same_env = [key for key in data if key == env_id or _env_key(key) == _env_key(env_id)]
    if same_env:
        name = same_env[0]
    elif "default" in data:
        name = "default"
    else:
        close = difflib.get_close_matches(env_id, list(data), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"{path}: no entry for env id {env_id!r} and no 'default' block in file {path}{hint}")
    block = data[name]
    if overrides:
        if not isinstance(block, dict):
            raise ConfigError(f"{path}: block {name!r}: expected a mapping of hyperparameters, got {block!r}")
        merged = {**block, **overrides}
        if isinstance(block.get("env_kwargs"), dict) and isinstance(overrides.get("env_kwargs"), dict):
            # --env-kwargs refines the block's env kwargs (rl-zoo3 replaces them, dropping e.g. action_type)
            merged["env_kwargs"] = {**block["env_kwargs"], **overrides["env_kwargs"]}
        block = merged
    return _validate_block(block, path, algo, name, _algo_params(algo_class))


def _select_block(data: dict[str, Any], path: Path, env_id: str) -> str:
    same_env = [key for key in data if key == env_id or _env_key(key) == _env_key(env_id)]
    if same_env:
        return same_env[0]
    if "default" in data:
        return "default"
    close = difflib.get_close_matches(env_id, list(data), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ConfigError(f"{path}: no entry for env id {env_id!r} and no 'default' block in file {path}{hint}")


#: Keys of a team-training block (``zoo_configs/teams.yml``) outside ``teams``.
TEAMS_TOP_KEYS = ("n_envs", "n_timesteps", "env_kwargs", "teams")
#: A team's key that is not a hyperparameter of its algorithm: the saved zip its actor starts from.
INIT_ACTOR_KEY = "init_actor_from"
#: A team's key that is not a hyperparameter of its algorithm: with ``init_actor_from``, also copy the zip's critic (and
#: critic target), which needs a critic of the same inputs (MADDPG ``see_opponents: false``).
INIT_CRITIC_KEY = "init_critic"
#: A team's keys that are not hyperparameters of its algorithm: in its first ``scripted_copies`` env copies the env's
#: scripted policy ``scripted_policy`` plays it (opponent mixing, :meth:`sb3_marl.teams.TeamTrainer.script`).
SCRIPTED_COPIES_KEY, SCRIPTED_POLICY_KEY = "scripted_copies", "scripted_policy"
#: A team's keys that are not hyperparameters of its algorithm: its actor is first fitted to the env's scripted policy
#: ``clone_policy`` on ``clone_steps`` env steps of data, with ``clone_gradient_steps`` Adam steps
#: (:mod:`sb3_marl.teams.behaviour_cloning`).
CLONE_POLICY_KEY, CLONE_STEPS_KEY, CLONE_GRADIENT_STEPS_KEY = "clone_policy", "clone_steps", "clone_gradient_steps"
#: ``clone_steps`` when only ``clone_policy`` is given.
DEFAULT_CLONE_STEPS = 1000
_TEAM_RUN_KEYS = (
    "algo",
    INIT_ACTOR_KEY,
    INIT_CRITIC_KEY,
    SCRIPTED_COPIES_KEY,
    SCRIPTED_POLICY_KEY,
    CLONE_POLICY_KEY,
    CLONE_STEPS_KEY,
    CLONE_GRADIENT_STEPS_KEY,
)
#: Keys of a block that belong to the whole run, not to one team's algorithm.
_RUN_KEYS = frozenset({"n_envs", "n_timesteps", "env_kwargs", "normalize", "frame_stack", "num_cpus"})


@dataclass(frozen=True)
class TeamsConfig:
    """
    A team-training block: one run, one model per team.

    :param n_envs: env copies of the shared env
    :param n_timesteps: agent-steps of the shared env (every agent of every copy)
    :param env_kwargs: env keyword arguments
    :param algos: team -> ``--algo`` name
    :param hyperparams: team -> typed keyword arguments of its algorithm (``policy`` included)
    :param saved: the block as plain data (``config.yml``)
    :param init_actor_from: team -> the saved zip its actor starts from (``teams.<team>.init_actor_from``, a key of the
        run rather than of the team's algorithm: :mod:`sb3_marl.teams.warm_start`)
    :param scripted: team -> ``(scripted_policy, scripted_copies)`` (opponent mixing)
    :param cloned: team -> ``(clone_policy, clone_steps)`` (:mod:`sb3_marl.teams.behaviour_cloning`)
    :param init_critic: teams whose critic is copied from ``init_actor_from`` too (``teams.<team>.init_critic: true``)
    :param clone_gradient_steps: team -> Adam steps of its clone's fit, for the teams that set ``clone_gradient_steps``
    """

    n_envs: int
    n_timesteps: int
    env_kwargs: dict[str, Any]
    algos: dict[str, str]
    hyperparams: dict[str, dict[str, Any]]
    saved: dict[str, Any]
    init_actor_from: dict[str, str] = field(default_factory=dict)
    scripted: dict[str, tuple[str, int]] = field(default_factory=dict)
    cloned: dict[str, tuple[str, int]] = field(default_factory=dict)
    init_critic: frozenset[str] = frozenset()
    clone_gradient_steps: dict[str, int] = field(default_factory=dict)


def _init_critic(team_block: Mapping[str, Any], where: str) -> bool:
    """:return: a team's ``init_critic`` (default False); it needs ``init_actor_from``"""
    value = team_block.get(INIT_CRITIC_KEY, False)
    if not isinstance(value, bool):
        raise ConfigError(f"{where}: {INIT_CRITIC_KEY} must be true or false, got {value!r}")
    if value and INIT_ACTOR_KEY not in team_block:
        raise ConfigError(f"{where}: {INIT_CRITIC_KEY} copies the critic of {INIT_ACTOR_KEY}'s zip: set {INIT_ACTOR_KEY}")
    return value


def _scripted(team_block: Mapping[str, Any], n_envs: int, where: str) -> tuple[str, int] | None:
    """:return: a team's ``(scripted_policy, scripted_copies)``, or None without them"""
    if SCRIPTED_COPIES_KEY not in team_block and SCRIPTED_POLICY_KEY not in team_block:
        return None
    policy, copies = team_block.get(SCRIPTED_POLICY_KEY), team_block.get(SCRIPTED_COPIES_KEY)
    if not isinstance(policy, str) or not policy:
        raise ConfigError(
            f"{where}: {SCRIPTED_COPIES_KEY} needs {SCRIPTED_POLICY_KEY}: the name of one of the env's scripted "
            f"policies (e.g. rule for the defense game's attackers), got {policy!r}"
        )
    count = _as_int(copies, f"{where}, key {SCRIPTED_COPIES_KEY!r}", minimum=1)
    if count >= n_envs:
        raise ConfigError(
            f"{where}: {SCRIPTED_COPIES_KEY}={count} must be below n_envs={n_envs} (the team's model must play some "
            "copies): lower it or raise n_envs"
        )
    return policy, count


def _cloned(team_block: Mapping[str, Any], where: str) -> tuple[str, int] | None:
    """:return: a team's ``(clone_policy, clone_steps)``, or None without them"""
    if not any(key in team_block for key in (CLONE_POLICY_KEY, CLONE_STEPS_KEY, CLONE_GRADIENT_STEPS_KEY)):
        return None
    policy = team_block.get(CLONE_POLICY_KEY)
    if not isinstance(policy, str) or not policy:
        given = " and ".join(key for key in (CLONE_STEPS_KEY, CLONE_GRADIENT_STEPS_KEY) if key in team_block)
        what = f"{given} {'need' if ' and ' in given else 'needs'} {CLONE_POLICY_KEY}:" if given else f"{CLONE_POLICY_KEY}:"
        raise ConfigError(
            f"{where}: {what} the name of one of the env's scripted policies (e.g. rule for the defense game's "
            f"attackers), got {policy!r}"
        )
    if INIT_ACTOR_KEY in team_block:
        raise ConfigError(
            f"{where}: {CLONE_POLICY_KEY} and {INIT_ACTOR_KEY} both set the actor's starting weights: keep one of them"
        )
    steps = _as_int(team_block.get(CLONE_STEPS_KEY, DEFAULT_CLONE_STEPS), f"{where}, key {CLONE_STEPS_KEY!r}", minimum=1)
    return policy, steps


def _clone_gradient_steps(team: str, team_block: Mapping[str, Any], where: str) -> dict[str, int]:
    """:return: ``{team: clone_gradient_steps}``, or nothing when the block does not set it"""
    if CLONE_GRADIENT_STEPS_KEY not in team_block:
        return {}
    return {team: _as_int(team_block[CLONE_GRADIENT_STEPS_KEY], f"{where}, key {CLONE_GRADIENT_STEPS_KEY!r}", minimum=1)}


def _split_team_overrides(overrides: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``team.key`` overrides go to that team's block, the others to the top level."""
    top: dict[str, Any] = {}
    per_team: dict[str, dict[str, Any]] = {}
    for key, value in (overrides or {}).items():
        team, dot, rest = key.partition(".")
        if dot and rest:
            per_team.setdefault(team, {})[rest] = value
        else:
            top[key] = value
    return top, per_team


def _init_actor_path(value: Any, where: str) -> str:
    """:return: a team's ``init_actor_from`` (only its type is checked here: the file is read when a run starts)"""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: {INIT_ACTOR_KEY} must be the path of a saved .zip, got {value!r}")
    return value


def _validate_team_entry(
    team_block: Any, path: Path, where: str, algos: Mapping[str, type]
) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """:return: a team's algo name, its typed hyperparameters and their plain form (keys of the run excluded)"""
    if not isinstance(team_block, dict) or "algo" not in team_block:
        raise ConfigError(
            f"{path}: block {where!r}: expected a mapping with 'algo' (one of {sorted(algos)}), got {team_block!r}"
        )
    algo = team_block["algo"]
    if algo not in algos:
        close = difflib.get_close_matches(str(algo), list(algos), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"{path}: block {where!r}: unknown algo {algo!r}; {hint}valid algos: {', '.join(sorted(algos))}")
    rest = {key: value for key, value in team_block.items() if key not in _TEAM_RUN_KEYS}
    misplaced = sorted(_RUN_KEYS & set(rest))
    if misplaced:
        raise ConfigError(f"{path}: block {where!r}: {misplaced} belong to the whole run: set them beside 'teams'")
    typed, saved = _validate_block(rest, path, str(algo), where, _algo_params(algos[algo]), require_timesteps=False)
    return str(algo), typed, saved


def _validate_teams_block(
    block: Any,
    path: Path,
    name: str,
    algos: Mapping[str, type],
    team_names: Collection[str] | None,
) -> TeamsConfig:
    prefix = f"{path}: block {name!r}"
    if not isinstance(block, dict):
        raise ConfigError(f"{prefix}: expected a mapping with {', '.join(TEAMS_TOP_KEYS)}, got {block!r}")
    for key in block:
        if key not in TEAMS_TOP_KEYS:
            close = difflib.get_close_matches(str(key), TEAMS_TOP_KEYS, n=1)
            hint = f"did you mean {close[0]!r}?" if close else "algorithm hyperparameters go under teams.<team>"
            raise ConfigError(f"{prefix}: unknown key {key!r} of a team-training block ({', '.join(TEAMS_TOP_KEYS)}); {hint}")
    if "n_timesteps" not in block:
        raise ConfigError(f"{prefix}: missing required key 'n_timesteps' (agent-steps of the shared env)")
    n_timesteps = _as_int(block["n_timesteps"], f"{prefix}, key 'n_timesteps'", minimum=1)
    n_envs = _as_int(block.get("n_envs", 1), f"{prefix}, key 'n_envs'", minimum=1)
    env_kwargs = _check_mapping(block.get("env_kwargs") or {}, f"{prefix}, key 'env_kwargs'")
    teams = block.get("teams")
    if not isinstance(teams, dict) or not teams:
        raise ConfigError(f"{prefix}: 'teams' must map each team name to {{algo: <name>, <hyperparameters>}}, got {teams!r}")
    if team_names is not None:
        for team in teams:
            if team not in team_names:
                close = difflib.get_close_matches(str(team), list(team_names), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(f"{prefix}: unknown team {team!r}; {hint}the env's teams are {sorted(team_names)}")
        absent = [team for team in team_names if team not in teams]
        if absent:
            raise ConfigError(f"{prefix}: no entry for team(s) {absent} under 'teams' (every team needs an algo)")
    out_algos: dict[str, str] = {}
    out_params: dict[str, dict[str, Any]] = {}
    saved_teams: dict[str, Any] = {}
    init_actor_from: dict[str, str] = {}
    scripted: dict[str, tuple[str, int]] = {}
    cloned: dict[str, tuple[str, int]] = {}
    clone_gradient_steps: dict[str, int] = {}
    init_critic: set[str] = set()
    for team, team_block in teams.items():
        where = f"{name}.teams.{team}"
        algo, typed, saved = _validate_team_entry(team_block, path, where, algos)
        if INIT_ACTOR_KEY in team_block:
            init_actor_from[team] = _init_actor_path(team_block[INIT_ACTOR_KEY], f"{path}: block {where!r}")
        script = _scripted(team_block, n_envs, f"{path}: block {where!r}")
        if script is not None:
            scripted[team] = script
        clone = _cloned(team_block, f"{path}: block {where!r}")
        if clone is not None:
            cloned[team] = clone
        clone_gradient_steps.update(_clone_gradient_steps(team, team_block, f"{path}: block {where!r}"))
        if _init_critic(team_block, f"{path}: block {where!r}"):
            init_critic.add(team)
        out_algos[team] = algo
        out_params[team] = typed
        saved_teams[team] = {
            "algo": algo,
            **saved,
            **({INIT_ACTOR_KEY: init_actor_from[team]} if team in init_actor_from else {}),
            **({INIT_CRITIC_KEY: True} if team in init_critic else {}),
            **({SCRIPTED_POLICY_KEY: scripted[team][0], SCRIPTED_COPIES_KEY: scripted[team][1]} if team in scripted else {}),
            **({CLONE_POLICY_KEY: cloned[team][0], CLONE_STEPS_KEY: cloned[team][1]} if team in cloned else {}),
            **({CLONE_GRADIENT_STEPS_KEY: clone_gradient_steps[team]} if team in clone_gradient_steps else {}),
        }
    saved_block = {"n_envs": n_envs, "n_timesteps": n_timesteps, "env_kwargs": env_kwargs, "teams": saved_teams}
    return TeamsConfig(
        n_envs,
        n_timesteps,
        dict(env_kwargs),
        out_algos,
        out_params,
        saved_block,
        init_actor_from,
        scripted,
        cloned,
        frozenset(init_critic),
        clone_gradient_steps,
    )


def load_team_hyperparams(
    path: str | Path,
    env_id: str,
    algos: Mapping[str, type],
    *,
    team_names: Collection[str] | None = None,
    overrides: dict[str, Any] | None = None,
) -> TeamsConfig:
    """
    Load a team-training block (``zoo_configs/teams.yml``)::

        DefenseAttackTeams-5v3-v0:
          n_envs: 16
          n_timesteps: !!float 2e6          # agent-steps of the shared env
          env_kwargs: {time_in_obs: true}
          teams:
            attacker: {algo: maddpg, learning_rate: !!float 1e-3}
            defender: {algo: maddpg, local_critic: true}

    Every team block is checked against its algorithm's ``__init__`` like a single-model block.

    :param path: the YAML file
    :param env_id: the env id whose block is wanted (else ``default``)
    :param algos: ``--algo`` name -> class (``sb3_marl.registry.ALGOS``)
    :param team_names: the env's teams (checked when given: unknown and missing teams are errors)
    :param overrides: ``-params`` values; ``<team>.<key>`` ones go to that team, ``env_kwargs`` refine the block's
    :return: the run's configuration
    :raises ConfigError: naming the file, the block, the key and the closest valid choice
    """
    path = Path(path)
    data = _read_file(path)
    name = _select_block(data, path, env_id)
    block = data[name]
    top, per_team = _split_team_overrides(overrides)
    if top or per_team:
        if not isinstance(block, dict):
            raise ConfigError(f"{path}: block {name!r}: expected a mapping, got {block!r}")
        block = copy.deepcopy(block)
        if isinstance(block.get("env_kwargs"), dict) and isinstance(top.get("env_kwargs"), dict):
            top = {**top, "env_kwargs": {**block["env_kwargs"], **top["env_kwargs"]}}
        block.update(top)
        teams = block.setdefault("teams", {})
        for team, values in per_team.items():
            if not isinstance(teams, dict) or team not in teams:
                raise ConfigError(f"{path}: block {name!r}: override {team}.* names no team of {sorted(teams or {})}")
            teams[team] = {**teams[team], **values}
    return _validate_teams_block(block, path, name, algos, team_names)


def validate_teams_file(path: str | Path, algos: Mapping[str, type], valid_env_ids: Collection[str] | None = None) -> None:
    """
    Validate every block of a team-training YAML file.

    :param path: the file
    :param algos: ``--algo`` name -> class
    :param valid_env_ids: if given, every top-level key must be ``default`` or one of these
    :raises ConfigError: on the first problem found
    """
    path = Path(path)
    for name, block in _read_file(path).items():
        if valid_env_ids is not None and name != "default" and name not in valid_env_ids:
            close = difflib.get_close_matches(name, list(valid_env_ids), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{path}: unknown env id {name!r}{hint}")
        _validate_teams_block(block, path, name, algos, None)


def validate_file(
    path: str | Path, algo: str, algo_class: type | None = None, valid_env_ids: Collection[str] | None = None
) -> None:
    """
    Validate every block of an rl-zoo style YAML file.

    :param path: path of the YAML file
    :param algo: algorithm name, used in error messages
    :param algo_class: algorithm class whose ``__init__`` parameters are the allowed keys (any key if ``None``)
    :param valid_env_ids: if given, every top-level key must be ``default`` or one of these env ids
    :raises ConfigError: on the first problem found
    """
    path = Path(path)
    data = _read_file(path)
    params = _algo_params(algo_class)
    for name, block in data.items():
        if valid_env_ids is not None and name != "default" and name not in valid_env_ids:
            close = difflib.get_close_matches(name, list(valid_env_ids), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{path}: unknown env id {name!r}{hint}")
        _validate_block(block, path, algo, name, params)


def check_batch_size(hyperparams: dict[str, Any], rollout_size: int, *, path: str | Path | None = None) -> None:
    """
    Check that ``batch_size`` divides the rollout size of an on-policy algorithm.

    One env copy holds several agents, so the rollout has ``n_steps * n_envs * n_agents`` samples; only the
    caller knows the number of agents, hence ``rollout_size`` is passed in. Nothing is checked without ``batch_size``.

    :param hyperparams: hyperparameters as returned by :func:`load_hyperparams`
    :param rollout_size: ``n_steps * n_envs * n_agents``
    :param path: config file, used as the start of the error message
    :raises ConfigError: if ``batch_size`` does not divide ``rollout_size``
    """
    prefix = f"{path}: " if path is not None else ""
    batch_size = hyperparams.get("batch_size")
    if batch_size is None:
        return
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1 or rollout_size < 1:
        raise ConfigError(f"{prefix}batch_size ({batch_size!r}) and rollout size ({rollout_size!r}) must be positive integers")
    if rollout_size % batch_size == 0:
        return
    small = [d for d in range(1, int(rollout_size**0.5) + 1) if rollout_size % d == 0]
    divisors = set(small) | {rollout_size // d for d in small}
    nearest = sorted(sorted(divisors, key=lambda d: (abs(d - batch_size), d))[:3])
    raise ConfigError(
        f"{prefix}batch_size {batch_size} does not divide n_steps x copies x agents = {rollout_size}; "
        f"pick a divisor such as {', '.join(map(str, nearest))}"
    )
