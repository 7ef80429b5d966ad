"""
Dataclass fields read from a flat YAML mapping: the keys of a team-training block (:mod:`sb3_marl.teams.schema`).

A field made by :func:`knob` is a key of the block under the field's name: its type annotation says how its value is
checked (``bool``, ``int``, ``float``, ``str``, a mapping, or one of those or ``None``), its ``help`` says what it is
(error messages quote it), its default makes it optional. A field typed ``Part | None``, where ``Part`` is a
dataclass of knobs, is a group of keys of the same flat mapping: the part is there when one of its keys is given (a
false flag aside), and then its required keys must be given too. So a new key is one field, in one place::

    @dataclass(frozen=True)
    class Clone:
        clone_policy: str = knob("the name of one of the env's scripted policies")
        clone_steps: int = knob("env steps of data", default=1000, minimum=1)
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from sb3_marl.config_values import ConfigError, as_float, as_int, check_mapping

__all__ = ["knob", "knob_names", "plain_knobs", "read_knobs"]

T = TypeVar("T")
_HELP = "help"
_MINIMUM = "minimum"


def knob(
    help: str, *, default: Any = dataclasses.MISSING, factory: Callable[[], Any] | None = None, minimum: int | None = None
) -> Any:
    """
    :param help: what the key is, as an error message quotes it (``clone_steps must be ...``)
    :param default: its value when it is not given (no default nor ``factory``: the key is required)
    :param factory: makes its value when it is not given (a mapping's ``dict``)
    :param minimum: the least value of an ``int`` key
    :return: a dataclass field read from the block's key of the field's name
    """
    metadata = {_HELP: help, _MINIMUM: minimum}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


_FIELDS: dict[type, tuple[tuple[dataclasses.Field[Any], Any], ...]] = {}


def _fields(cls: type) -> tuple[tuple[dataclasses.Field[Any], Any], ...]:
    """:return: ``cls``'s knob fields and parts, with their resolved types"""
    if cls not in _FIELDS:
        hints = typing.get_type_hints(cls)
        _FIELDS[cls] = tuple(
            (f, hints[f.name]) for f in dataclasses.fields(cls) if f.init and (_HELP in f.metadata or _part(hints[f.name]))
        )
    return _FIELDS[cls]


def _part(kind: Any) -> type | None:
    """:return: ``Part`` for a ``Part | None`` annotation whose ``Part`` is a dataclass, else None"""
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        args = [arg for arg in typing.get_args(kind) if arg is not type(None)]
        if len(args) == 1 and dataclasses.is_dataclass(args[0]):
            return typing.cast(type, args[0])
    return None


def _required(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def knob_names(cls: type) -> tuple[str, ...]:
    """:return: every key ``cls`` reads, its parts' included, in field order"""
    names: list[str] = []
    for f, kind in _fields(cls):
        part = _part(kind)
        names.extend(knob_names(part) if part is not None else [f.name])
    return tuple(names)


def _given(block: Mapping[str, Any], f: dataclasses.Field[Any]) -> bool:
    """A key is given when the block has it; a flag set to false is the same as no flag."""
    return f.name in block and not (block[f.name] is False and f.default is False)


def _check(value: Any, kind: Any, f: dataclasses.Field[Any], where: str) -> Any:
    """:return: ``value`` as the field's type; ConfigError naming the key and what it must be"""
    args = [arg for arg in typing.get_args(kind) if arg is not type(None)]
    base = args[0] if typing.get_origin(kind) in (typing.Union, types.UnionType) and len(args) == 1 else kind
    help_text = f.metadata[_HELP]
    if base is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {f.name} must be true or false, got {value!r}")
        return value
    if base is int:
        return as_int(value, f"{where}, key {f.name!r}", minimum=f.metadata[_MINIMUM])
    if base is float:
        return as_float(value, f"{where}, key {f.name!r}")
    if base is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where}: {f.name} must be {help_text}, got {value!r}")
        return value
    if typing.get_origin(base) is dict:
        return dict(check_mapping({} if value is None else value, f"{where}, key {f.name!r}"))
    raise TypeError(f"knob {f.name!r}: unsupported type {kind!r}")  # pragma: no cover - a programming error


def _read_part(cls: type[T], block: Mapping[str, Any], where: str) -> T | None:
    """:return: the part, None when none of its keys is given; ConfigError when a required one is missing"""
    own = [f for f, _ in _fields(cls)]
    given = [f.name for f in own if _given(block, f)]
    if not given:
        return None
    for f in own:
        if _required(f) and f.name not in block:
            others = " and ".join(given)
            verb = "need" if len(given) > 1 else "needs"
            raise ConfigError(f"{where}: {others} {verb} {f.name}: {f.metadata[_HELP]}, got None")
    return cls(**read_knobs(cls, block, where))


def read_knobs(cls: type, block: Mapping[str, Any], where: str) -> dict[str, Any]:
    """
    :param cls: a dataclass with :func:`knob` fields and parts
    :param block: the flat mapping (its other keys are left alone)
    :param where: the start of the error messages (file and block)
    :return: field name -> checked value, for every knob given and every part (None when absent); the caller adds
        the fields that are not knobs and builds ``cls``
    :raises ConfigError: for a missing required key or a value of the wrong type, naming the key
    """
    values: dict[str, Any] = {}
    for f, kind in _fields(cls):
        part = _part(kind)
        if part is not None:
            values[f.name] = _read_part(part, block, where)
        elif f.name in block:
            values[f.name] = _check(block[f.name], kind, f, where)
        elif _required(f):
            raise ConfigError(f"{where}: missing required key {f.name!r} ({f.metadata[_HELP]})")
    return values


def plain_knobs(obj: Any) -> dict[str, Any]:
    """:return: the flat YAML form of a dataclass's knobs and parts: every value but None and false flags"""
    out: dict[str, Any] = {}
    for f, kind in _fields(type(obj)):
        value = getattr(obj, f.name)
        if _part(kind) is not None:
            out.update(plain_knobs(value) if value is not None else {})
        elif value is not None and value is not False:
            out[f.name] = value
    return out
