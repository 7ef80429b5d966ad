"""
Warm start of a team's actor from a saved model (``teams.<team>.init_actor_from: PATH`` in ``zoo_configs/teams.yml``,
or ``-params defender.init_actor_from:PATH``).

Before a team run learns, the saved model's actor and actor target (the decentralized policy: one agent's observation
to its action) are copied into the team's freshly built model, e.g. the defenders of a Table 2 run (rule attackers) to
start a Table 3 run (learned attackers). The critic is *not* copied: a team's centralized critic also sees the other
team's observations and actions (SPEC B12), so its input width differs from the critic of a model trained alone, and
what it estimates (returns against other opponents) differs too; it starts fresh. With ``init_critic: true`` and a
MADDPG team whose critic does not see the other team (``critic_sees_opponents: false``: the critic of a single-team
run, whose inputs the zip's critic has), the critic and critic target are copied as well, so the team goes on learning
from where the saved run stopped. The optimizers start fresh.

The copy is refused, with the key, the path and the fix in the message, when the file is missing or not saved by this
package, when its algorithm class differs from the team's, when its actor's observation or action space differs from
the team's, when it was trained with other env kwargs (same shapes can still mean other inputs, e.g.
``attacker_order``), when it was trained on normalized observations (team runs do not normalize, so the statistics
could not be applied) and when the actor's layers differ (``policy_kwargs.net_arch``).

The weights go in with SB3's own :meth:`~stable_baselines3.common.base_class.BaseAlgorithm.set_parameters` (the team
policy's state dict with the actor entries replaced); the zip is read with :func:`sb3_marl.saving.load`, which
unpickles nothing, and a zip it refuses (an entry that could run code or build an env, a size above the budget, a
broken or truncated file) is a :class:`WarmStartError` naming the key and the reason.

A resumed team run loads its models from a team checkpoint and never calls this: the warm start is applied once, when
a run starts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import get_algo
from sb3_marl.safe_load import json_to_space
from sb3_marl.safe_yaml import read_yaml_file
from sb3_marl.saving import load, read_metadata

#: Algorithm class -> the policy sub-modules that make its actor.
ACTOR_MODULES: dict[type[BaseAlgorithm], tuple[str, ...]] = {MADDPG: ("actor", "actor_target")}
#: The MADDPG policy sub-modules that make its critic (``init_critic``).
CRITIC_MODULES: tuple[str, ...] = ("critic", "critic_target")
#: The team keys of a warm start (:class:`sb3_marl.teams.schema.WarmStart`), named by the messages.
INIT_ACTOR_KEY, INIT_CRITIC_KEY = "init_actor_from", "init_critic"
#: Files rl-zoo3 / ``train.py`` write beside a zip trained on normalized observations.
_NORMALIZE_FILE = "vecnormalize.pkl"
#: Env options of the defense game that change only the rewards (not what an actor observes or does): a zip trained
#: with other values of these still fits.
REWARD_ONLY_OPTIONS: frozenset[str] = frozenset({"lam", "event_bonus", "attacker_event_bonus", "attacker_shaping_gamma"})


class WarmStartError(ValueError):
    """A saved model that cannot warm-start a team's actor."""


def _space_text(space: spaces.Space) -> str:
    if isinstance(space, spaces.Box):
        return f"Box{tuple(space.shape)}"
    return str(space)


def _normalized(path: Path) -> Path | None:
    """:return: the normalization statistics or the config asking for them, beside a zip (rl-zoo3's layout), or None"""
    params = path.with_suffix("")  # <log>/<env>.zip -> <log>/<env>/ (config.yml, vecnormalize.pkl)
    for candidate in (params / _NORMALIZE_FILE, path.parent / _NORMALIZE_FILE):
        if candidate.is_file():
            return candidate
    config = params / "config.yml"
    if config.is_file():
        data = read_yaml_file(config, what="run config")  # bounded: a hostile config.yml is refused, not expanded
        if isinstance(data, dict) and data.get("normalize"):
            return config
    return None


def check_source(model: BaseAlgorithm, path: str | Path, team: str, env: Any = None) -> dict[str, Any]:
    """
    Check that a saved model can warm-start a team model's actor.

    :param model: the team's freshly built model
    :param path: the saved zip
    :param team: the team's name (for the messages)
    :param env: the team's view of the shared env (its ``scenario`` gives the run's env id and kwargs; default: the
        model's env)
    :return: the zip's metadata
    :raises WarmStartError: naming the key, the path and the fix
    """
    key = f"teams.{team}.{INIT_ACTOR_KEY}"
    path = Path(path)
    if not path.is_file():
        raise WarmStartError(
            f"{key}: no saved model at {path}: give the .zip of a finished run (e.g. "
            "results/runs/maddpg_tuned_5v3_s0/train/maddpg/DefenseAttack-5v3-v0_1/DefenseAttack-5v3-v0.zip), or remove the key"
        )
    try:
        metadata = read_metadata(path)
    except ValueError as err:  # a broken zip, or metadata outside the allow-list (UnsafeModelFileError)
        raise WarmStartError(f"{key}: {err}") from err
    if metadata is None:
        raise WarmStartError(f"{key}: {path} was not saved by sb3_marl (no metadata member); use a zip saved by train.py")
    classes = {cls: names for cls, names in ACTOR_MODULES.items() if isinstance(model, cls)}
    if not classes:
        raise WarmStartError(
            f"{key}: the {team} team's algorithm is {type(model).__name__}; warm-starting an actor is supported for "
            f"{', '.join(cls.__name__ for cls in ACTOR_MODULES)} team models: remove the key or change teams.{team}.algo"
        )
    saved_algo = str(metadata.get("algo"))
    saved_class = get_algo(saved_algo)
    if saved_class is not type(model):
        raise WarmStartError(
            f"{key}: {path} holds a {saved_class.__name__} model (--algo {saved_algo}); the {team} team is a "
            f"{type(model).__name__}: give a zip of the same algorithm or change teams.{team}.algo"
        )
    env = env if env is not None else model.get_env()
    scenario = dict(getattr(env, "scenario", {}) or {})
    trained = f"{metadata.get('env_id')} with env_kwargs {metadata.get('env_kwargs') or {}}"
    given = f"{scenario.get('env_id')} with env_kwargs {scenario.get('env_kwargs') or {}}"
    for what, saved_json, own in (
        ("observation", metadata.get("observation_space"), model.observation_space),
        ("action", metadata.get("action_space"), model.action_space),
    ):
        saved_space = json_to_space(saved_json or {}, f"{path}: {what}_space")
        if saved_space != own:
            raise WarmStartError(
                f"{key}: the actor in {path} was trained on {what}s {_space_text(saved_space)} ({trained}); the {team}s "
                f"of this run have {_space_text(own)} ({given}): use a zip of the same scenario and env_kwargs"
            )
    # Options that change only the rewards leave the actor's inputs and outputs as they were.
    saved_kwargs = {k: v for k, v in dict(metadata.get("env_kwargs") or {}).items() if k not in REWARD_ONLY_OPTIONS}
    own_kwargs = {k: v for k, v in dict(scenario.get("env_kwargs") or {}).items() if k not in REWARD_ONLY_OPTIONS}
    differing = sorted(
        k for k in set(saved_kwargs) | set(own_kwargs) if saved_kwargs.get(k, "<default>") != own_kwargs.get(k, "<default>")
    )
    if differing:
        detail = ", ".join(
            f"{k}: {saved_kwargs.get(k, '<default>')!r} there, {own_kwargs.get(k, '<default>')!r} here" for k in differing
        )
        raise WarmStartError(
            f"{key}: {path} was trained with other env_kwargs ({detail}); the same observation shape can then hold other "
            "inputs: give the run the zip's env_kwargs (--env-kwargs) or use a zip trained with this run's"
        )
    try:
        stats = _normalized(path)
    except ValueError as err:  # the run's config.yml beside the zip is not bounded YAML data (ConfigError)
        raise WarmStartError(f"{key}: {err}") from err
    if stats is not None:
        raise WarmStartError(
            f"{key}: {path} was trained on normalized observations ({stats}); team runs do not normalize observations, so "
            "its actor would see other inputs: use a zip trained without normalize"
        )
    return metadata


def warm_start_actor(
    model: BaseAlgorithm, path: str | Path, team: str, env: Any = None, copy_critic: bool = False
) -> dict[str, Any]:
    """
    Copy a saved model's actor (and actor target) weights into a team's freshly built model; its critic stays as built
    unless ``copy_critic``.

    :param model: the team's model, before it learns
    :param path: the saved zip (``init_actor_from``)
    :param team: the team's name (for the messages)
    :param env: the team's view of the shared env (default: the model's env)
    :param copy_critic: also copy the critic and critic target (``init_critic``): the team's critic must have the
        zip's inputs, i.e. not see the other team (MADDPG ``critic_sees_opponents: false``), and its layers
    :return: what was copied: ``path``, ``algo``, ``env_id``, ``env_kwargs``, ``num_timesteps`` of the source, ``modules``
    :raises WarmStartError: see :func:`check_source`; also when the actors' (or critics') layers differ
    """
    metadata = check_source(model, path, team, env)
    try:
        with th.random.fork_rng(devices=[]):  # building the source model draws initial weights: keep the run's stream
            source = load(path, env=None, device=str(model.device))
    except ValueError as err:  # refused (UnsafeModelFileError) or broken (BrokenModelFileError): nothing was copied
        raise WarmStartError(f"teams.{team}.{INIT_ACTOR_KEY}: {err}") from err
    modules = next(names for cls, names in ACTOR_MODULES.items() if isinstance(model, cls))
    if copy_critic:
        if int(getattr(model, "n_opponents", 0)):
            raise WarmStartError(
                f"teams.{team}.{INIT_CRITIC_KEY}: this team's critic also sees the other team (SPEC B12), the critic in "
                f"{path} does not: set teams.{team}.critic_sees_opponents: false, or drop {INIT_CRITIC_KEY}"
            )
        modules = (*modules, *CRITIC_MODULES)
    source_state = source.policy.state_dict()
    state = model.policy.state_dict()
    copied = [name for name in state if name.split(".", 1)[0] in modules]
    mismatched = [
        f"{name} {tuple(source_state[name].shape) if name in source_state else 'missing'} there, "
        f"{tuple(state[name].shape)} here"
        for name in copied
        if name not in source_state or source_state[name].shape != state[name].shape
    ]
    if mismatched:
        raise WarmStartError(
            f"teams.{team}.{INIT_ACTOR_KEY}: the {'actor or critic' if copy_critic else 'actor'} in {path} has other "
            f"layers ({'; '.join(mismatched)}): set teams.{team}.policy_kwargs.net_arch (and activation_fn) to the zip's"
        )
    state.update({name: source_state[name] for name in copied})
    # SB3's own loader of parameters (the policy's state dict, strict): entries not copied are the model's own.
    model.set_parameters({"policy": dict(state)}, exact_match=False, device=model.device)  # type: ignore[dict-item]
    return {
        "path": str(path),
        "algo": str(metadata.get("algo")),
        "env_id": metadata.get("env_id"),
        "env_kwargs": dict(metadata.get("env_kwargs") or {}),
        "num_timesteps": int(metadata.get("num_timesteps") or 0),
        "modules": list(modules),
    }
