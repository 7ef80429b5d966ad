"""Safe loader and schema for rl-zoo style hyperparameter files (``zoo_configs/<algo>.yml``).

Files are read by the bounded YAML reader of :mod:`sb3_marl.safe_yaml` (no Python tags, no alias bombs, no duplicate
keys, a size cap) and each block is checked against the ``__init__`` signature of the algorithm class
(:mod:`sb3_marl.config_schema`). Nothing is evaluated or imported: rl-zoo3's ``"dict(...)"`` strings are read as data
(:mod:`sb3_marl.safe_literal`), activation functions and optimizers come from allow-lists. Team-training blocks are
:mod:`sb3_marl.teams.schema`'s.
"""

from __future__ import annotations

import difflib
from collections.abc import Collection
from pathlib import Path
from typing import Any

from sb3_marl.config_schema import META_KEYS, check_overrides, schema_for, select_block, validate_block
from sb3_marl.config_values import ConfigError
from sb3_marl.safe_yaml import read_config_file, read_yaml_file

__all__ = [
    "META_KEYS",
    "ConfigError",
    "check_batch_size",
    "check_overrides",
    "load_hyperparams",
    "read_yaml_file",
    "validate_file",
]

#: Names of the team-training schema that this module exported before it moved (:mod:`sb3_marl.config_teams`).
_FORMER_TEAM_NAMES = frozenset(
    "CLONE_GRADIENT_STEPS_KEY CLONE_POLICY_KEY CLONE_STEPS_KEY DEFAULT_CLONE_STEPS INIT_ACTOR_KEY INIT_CRITIC_KEY "
    "SCRIPTED_COPIES_KEY SCRIPTED_POLICY_KEY TEAMS_TOP_KEYS TeamsConfig load_team_hyperparams validate_teams_file".split()
)


def __getattr__(name: str) -> Any:
    """The former team-training names, imported when first asked for (the loader here has no team knowledge)."""
    if name in _FORMER_TEAM_NAMES:
        from sb3_marl import config_teams

        return getattr(config_teams, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    :param overrides: values replacing the block's (``-params`` / ``--env-kwargs``), checked like the file's (check
        them first with :func:`check_overrides` to have their mistakes blamed on them rather than on the file)
    :return: ``(hyperparams, saved_hyperparams)``: typed values ready to use (schedules, torch classes, tuples)
        and a sorted plain-data copy that can be written back with ``yaml.safe_dump``
    :raises ConfigError: if the file or the block is invalid
    """
    path = Path(path)
    data = read_config_file(path)
    name = select_block(data, path, env_id)
    block = data[name]
    if overrides:
        if not isinstance(block, dict):
            raise ConfigError(f"{path}: block {name!r}: expected a mapping of hyperparameters, got {block!r}")
        merged = {**block, **overrides}
        if isinstance(block.get("env_kwargs"), dict) and isinstance(overrides.get("env_kwargs"), dict):
            # --env-kwargs refines the block's env kwargs (rl-zoo3 replaces them, dropping e.g. action_type)
            merged["env_kwargs"] = {**block["env_kwargs"], **overrides["env_kwargs"]}
        block = merged
    return validate_block(block, path, algo, name, schema_for(algo_class))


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
    data = read_config_file(path)
    schema = schema_for(algo_class)
    for name, block in data.items():
        if valid_env_ids is not None and name != "default" and name not in valid_env_ids:
            close = difflib.get_close_matches(name, list(valid_env_ids), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{path}: unknown env id {name!r}{hint}")
        validate_block(block, path, algo, name, schema)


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
