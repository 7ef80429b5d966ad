"""
Team keys that shape how a MADDPG/DDPG team model learns, mapped onto the model when the trainer builds it: the
actor-loss terms of :mod:`sb3_marl.maddpg.actor_terms` and the critic warm-up (the model's
``actor_learning_starts``). In a team's block they sit beside the algorithm's hyperparameters::

    teams:
      attacker: {algo: maddpg, mask_inactive_agents: true, bc_policy: rule, critic_warmup: 100000}

:param critic_warmup: agent-steps after ``learning_starts`` during which only the critic learns and the actor (and its
    target) stay as they are: for an actor copied from another run (``init_actor_from``) or cloned, so that a freshly
    initialised critic does not steer it before it has learned the actor's values
:param mask_inactive_agents: leave the agents that the env reports inactive out of the actor loss
    (:class:`~sb3_marl.maddpg.actor_terms.ActiveAgentMask`)
:param bc_policy: a scripted policy of the env for a Q-filtered cloning term of the actor loss
    (:class:`~sb3_marl.maddpg.actor_terms.QFilteredCloning`); the trainer labels the replayed observations with it
:param bc_weight: weight of that term (with ``bc_policy`` only)
:param see_opponents: the former name of MADDPG's ``critic_sees_opponents`` (:mod:`sb3_marl.common.opponent_critic`),
    the one team key still read under an old name (:data:`RENAMED_KEYS`)
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Mapping
from typing import Any

from sb3_marl.common.opponent_critic import CRITIC_SEES_OPPONENTS
from sb3_marl.config_schema import Schema, schema_for
from sb3_marl.config_values import ConfigError
from sb3_marl.maddpg.actor_terms import ActiveAgentMask, ActorTerm, QFilteredCloning

__all__ = ["LEARNER_KEYS", "RENAMED_KEYS", "build_team_model", "check_renamed_keys", "takes_actor_terms", "team_schema"]

#: Former team keys -> their names now: still read, because committed files hold them (the Table 3 run records of
#: the fully warm rows, ``results/**/runs/teams_*_fw_*/result.json``, in their ``hyperparams`` and ``config_yml``, and
#: the pinned runs of ``tests/test_learner_reference_run.py``). The config loader warns of them
#: (:func:`check_renamed_keys`, a FutureWarning naming the new key); :func:`build_team_model` passes them on under
#: the new name. This is the one place that knows them.
RENAMED_KEYS = {"see_opponents": CRITIC_SEES_OPPONENTS}


def _learner_options(
    critic_warmup: int = 0,
    mask_inactive_agents: bool = False,
    bc_policy: str | None = None,
    bc_weight: float = 1.0,
    see_opponents: bool = True,
) -> None:
    """The keys and their types, as a signature the config schema reads (see the module docstring)."""


_OPTIONS = inspect.signature(_learner_options).parameters
#: the team keys of this module
LEARNER_KEYS = tuple(_OPTIONS)


def takes_actor_terms(algo_class: type) -> bool:
    """:return: whether ``algo_class`` learns with actor-loss terms (MADDPG and its DDPG)"""
    try:
        return "actor_terms" in inspect.signature(algo_class).parameters
    except (TypeError, ValueError):
        return False


def team_schema(algo_class: type) -> Schema:
    """:return: what a team block of ``algo_class`` may hold: its ``__init__``'s keys, and this module's if it applies"""
    schema = schema_for(algo_class)
    if schema.params is None or not takes_actor_terms(algo_class):
        return schema
    params = {name: param for name, param in schema.params.items() if name != "actor_terms"}
    return Schema({**params, **_OPTIONS}, schema.policies)


def check_renamed_keys(team_block: Mapping[str, Any], prefix: str, team: str) -> None:
    """
    Warn of each former key name in a team's block (:data:`RENAMED_KEYS`).

    :param team_block: the team's block
    :param prefix: the start of the messages (file and block)
    :param team: the team
    :raises ConfigError: if the block also sets the key's new name, to another value
    """
    for old, new in RENAMED_KEYS.items():
        if old not in team_block:
            continue
        if new in team_block and team_block[new] != team_block[old]:
            raise ConfigError(f"{prefix}: teams.{team}.{old} was renamed {new}, and both are set: keep only {new}")
        warnings.warn(f"{prefix}: teams.{team}.{old} was renamed {new}: write {new}", FutureWarning, stacklevel=3)


def build_team_model(algo_class: type, policy: Any, env: Any, hyperparams: Mapping[str, Any], **kwargs: Any) -> Any:
    """
    :param algo_class: the team's algorithm
    :param policy: its policy
    :param env: the team's view
    :param hyperparams: its keyword arguments, with this module's keys for a MADDPG/DDPG team
    :param kwargs: more keyword arguments (seed, device, ...)
    :return: the model, its actor-loss terms and critic warm-up set
    :raises ValueError: for a key of this module on another algorithm, or a bad value
    """
    given = {key: hyperparams[key] for key in LEARNER_KEYS if key in hyperparams}
    rest = {key: value for key, value in hyperparams.items() if key not in given}
    if not given:
        return algo_class(policy, env, **rest, **kwargs)
    if not takes_actor_terms(algo_class):
        raise ValueError(f"{sorted(given)} apply to MADDPG/DDPG team models, not to {algo_class.__name__}: remove them")
    for old, new in RENAMED_KEYS.items():
        if old in given:
            if rest.get(new, given[old]) != given[old]:
                raise ValueError(f"{old} is the former name of {new}: set only {new}")
            rest[new] = given[old]
    warmup = int(given.get("critic_warmup", 0))
    if warmup < 0:
        raise ValueError(f"critic_warmup must be >= 0 agent-steps, got {given['critic_warmup']}")
    terms: list[ActorTerm] = []
    if given.get("mask_inactive_agents"):
        terms.append(ActiveAgentMask())
    bc_policy, bc_weight = given.get("bc_policy"), float(given.get("bc_weight", 1.0))
    if bc_policy is not None:
        terms.append(QFilteredCloning(bc_policy, bc_weight))
    elif not bc_weight > 0:
        raise ValueError(f"bc_weight must be > 0, got {bc_weight}; leave bc_policy unset for no cloning term")
    model = algo_class(policy, env, **rest, actor_terms=terms, **kwargs)
    model.actor_learning_starts = model.learning_starts + warmup
    return model
