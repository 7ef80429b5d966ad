"""
Env options that are the discount of a potential-based shaping, and so must be the gamma of the learner they shape.

Shaping ``F = gamma Phi(s') - Phi(s)`` leaves the optimal policies of the unshaped reward unchanged only for a learner
whose own discount is that ``gamma`` (Ng, Harada & Russell 1999). The env cannot see the learner, so an option passes
it: ``attacker_shaping_gamma`` of the defense game (the learned attackers' shaping) and ``shaping_gamma`` of the
warehouse with ``geodesic_shaping`` (every AGV's). An env declares them on its config class::

    SHAPING_DISCOUNTS = {"shaping_gamma": (None, "geodesic_shaping")}  # option -> (team, switch)

``team`` is the team whose learner's gamma it is (None: every agent's, one learner or teams of one gamma); ``switch``
is the option that turns the shaping on (None: a non-zero discount does). :func:`fill_shaping_discounts` fills the
option from the learner's gamma where the shaping is on and the option is missing or ``auto``, keeps an equal value,
and refuses another one.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

__all__ = [
    "AUTO",
    "ShapingDiscountError",
    "fill_learner_discounts",
    "fill_shaping_discounts",
    "learner_gamma",
    "shaping_discounts",
    "with_placeholder_discounts",
]

#: The value of a discount option that asks for the learner's gamma.
AUTO = "auto"
#: A valid discount, for checks that build the env before the learner's gamma is known.
PLACEHOLDER = 0.5


class ShapingDiscountError(ValueError):
    """A shaping discount that is not the gamma of the learner it shapes (or that no learner's gamma can fill)."""


def shaping_discounts(env_id: str) -> dict[str, tuple[str | None, str | None]]:
    """
    :param env_id: a registered parallel env id
    :return: option -> ``(team, switch)`` as the env's config class declares them (``SHAPING_DISCOUNTS``); empty for
        an id that is not registered or an env without such options
    """
    from pettingzoo.env_registry.exceptions import PettingZooRegistryError

    from sb3_marl.vec_env.env_factory import env_class_of, import_env_packages

    import_env_packages()
    try:
        env_class = env_class_of(env_id)
    except PettingZooRegistryError:
        return {}
    config_class = getattr(env_class, "config_class", None)
    return dict(getattr(config_class, "SHAPING_DISCOUNTS", None) or {})


def learner_gamma(algo_class: type | None, hyperparams: Mapping[str, Any]) -> float | None:
    """
    :param algo_class: the learner's algorithm class
    :param hyperparams: its keyword arguments
    :return: the discount it will use: ``gamma`` of ``hyperparams``, else the default of its ``__init__``; None for an
        algorithm without ``gamma``
    """
    if "gamma" in hyperparams:
        return float(hyperparams["gamma"])
    if algo_class is None:
        return None
    param = inspect.signature(algo_class).parameters.get("gamma")
    if param is None or not isinstance(param.default, int | float) or isinstance(param.default, bool):
        return None
    return float(param.default)


def _is_on(option: str, value: Any, switch: str | None, kwargs: Mapping[str, Any]) -> bool:
    """:return: whether the shaping that ``option`` discounts is on"""
    if value == AUTO:
        return True
    if switch is not None:
        return kwargs.get(switch) is True
    return value is not None and value != 0


def _registered(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """:return: ``env_kwargs`` over the id's own (which may set a switch)"""
    import pettingzoo

    return {**dict(pettingzoo.spec("parallel", env_id).kwargs or {}), **env_kwargs}


def with_placeholder_discounts(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """
    :param env_id: the env id
    :param env_kwargs: env keyword arguments as given (``--env-kwargs``)
    :return: a copy where every discount still to fill (missing while its shaping is on, or ``auto``) holds a valid
        placeholder, for the checks that build the env before the learner's gamma is known (the run fills the real one)
    """
    out = dict(env_kwargs)
    declared = shaping_discounts(env_id)
    if declared:
        kwargs = _registered(env_id, out)
        for option, (_, switch) in declared.items():
            value = kwargs.get(option)
            if _is_on(option, value, switch, kwargs) and (value is None or value == AUTO):
                out[option] = PLACEHOLDER
    return out


def fill_shaping_discounts(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    gamma_of_team: Callable[[str | None], float | None],
    where: str = "env_kwargs",
    error: type[Exception] = ShapingDiscountError,
) -> dict[str, Any]:
    """
    :param env_id: the env id (its config declares the options, :func:`shaping_discounts`)
    :param env_kwargs: the run's env keyword arguments
    :param gamma_of_team: team (None: every agent) -> the gamma of its learner (None: it has none)
    :param where: the start of the error message (the file and block, or the flag)
    :param error: the exception raised (the caller's own, e.g. ``ConfigError``; it takes the one-line message)
    :return: a copy of ``env_kwargs`` where each shaping that is on has its discount: filled from the learner's gamma
        when missing or ``auto``, kept when equal to it
    :raises ShapingDiscountError: (or ``error``) for a discount other than the learner's gamma, or one to fill without
        a gamma
    """
    declared = shaping_discounts(env_id)
    out = dict(env_kwargs)
    if not declared:
        return out
    kwargs = _registered(env_id, out)
    for option, (team, switch) in declared.items():
        value = kwargs.get(option)
        if not _is_on(option, value, switch, kwargs):
            continue
        whom = f"the {team} team" if team is not None else "every agent"
        gamma = gamma_of_team(team)
        if gamma is None:
            if value is None or value == AUTO:
                raise error(
                    f"{where}: {option} discounts the shaping of {whom}, whose algorithm has no gamma to fill it from: "
                    f"set {option} to a number"
                )
            continue
        if value is None or value == AUTO:
            out[option] = gamma
        elif isinstance(value, bool) or not isinstance(value, int | float) or float(value) != gamma:
            fix = f"{gamma} or {AUTO}" + (" (or leave it out)" if switch is not None else "")
            raise error(
                f"{where}: {option}={value!r} discounts the potential-based shaping of {whom} and must be its "
                f"learner's gamma {gamma}: set {option}: {fix}"
            )
    return out


def fill_learner_discounts(
    env_id: str,
    hyperparams: Mapping[str, Any],
    algo_class: type | None,
    where: str = "env_kwargs",
    error: type[Exception] = ShapingDiscountError,
) -> dict[str, Any] | None:
    """
    :func:`fill_shaping_discounts` for a run of one learner (every agent's gamma is its own).

    :param env_id: the env id
    :param hyperparams: the learner's hyperparameters (``env_kwargs`` and ``gamma`` read from them)
    :param algo_class: its algorithm class (the default ``gamma``)
    :param where: the start of the error message
    :param error: the exception raised
    :return: the filled ``env_kwargs``, or None when nothing changes
    """
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    gamma = learner_gamma(algo_class, hyperparams)
    filled = fill_shaping_discounts(env_id, env_kwargs, lambda team: gamma, where, error)
    return None if filled == env_kwargs else filled
