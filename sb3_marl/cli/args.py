"""Argument parsing shared by the entry points (rl-zoo3's flags, without its ``eval`` of values)."""

from __future__ import annotations

import argparse
import re
from typing import Any

from sb3_marl.config import ConfigError
from sb3_marl.safe_yaml import load_yaml

_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
#: Longest ``key:value`` value read (a command line holds at most 128 KiB per argument).
MAX_VALUE_BYTES = 16 * 1024


def parse_value(text: str, where: str = "value") -> Any:
    """
    Parse one ``key:value`` value as YAML data (never as Python code); ``3e-4`` is a float. The text is read by the
    bounded reader of :mod:`sb3_marl.safe_yaml` (at most :data:`MAX_VALUE_BYTES`, no alias bombs).

    :param text: the value text
    :param where: its name in error messages (e.g. ``-params gamma``)
    :return: the value
    :raises ConfigError: starting with ``where``
    """
    value = load_yaml(text, where, max_bytes=MAX_VALUE_BYTES) if text.strip() else ""
    if isinstance(value, str) and _FLOAT.match(value.strip()):
        return float(value)
    return value


class StoreDict(argparse.Action):
    """``key:value`` pairs into a dict, values parsed as YAML (rl-zoo3's StoreDict ``eval``s them); a bad pair exits 2
    with one line."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None
    ) -> None:
        out = {}
        for item in values:
            key, sep, value = item.partition(":")
            if not sep or not key:
                fail(parser, f"{option_string}: expected key:value, got {item[:80]!r}")
            try:
                out[key] = parse_value(value, f"{option_string} {key}")
            except ConfigError as err:
                fail(parser, f'{err} (values are YAML data, e.g. {key}:0.5 or {key}:"{{a: 1}}")')
        setattr(namespace, self.dest, out)


def add_unsafe_load_argument(parser: argparse.ArgumentParser) -> None:
    """``--unsafe-load``: the explicit opt-in to SB3's pickle-based loader (see :mod:`sb3_marl.safe_load`)."""
    parser.add_argument(
        "--unsafe-load",
        action="store_true",
        default=False,
        help="load with SB3's own loader, which unpickles the zip's data and can run code from it: only for trusted "
        "files, e.g. zips saved by plain SB3 (default: zips saved by this package load without unpickling)",
    )


def add_env_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags every entry point shares: env id, env kwargs, env packages."""
    parser.add_argument("--env", type=str, required=True, help="env id, e.g. mpe2/simple_spread_v3")
    parser.add_argument(
        "--env-kwargs", type=str, nargs="+", action=StoreDict, default=None, help="env keyword arguments (key:value)"
    )
    parser.add_argument(
        "--env-packages",
        "--gym-packages",
        dest="env_packages",
        type=str,
        nargs="+",
        default=[],
        help="modules to import first (they register PettingZoo envs with pettingzoo.register)",
    )


def fail(parser: argparse.ArgumentParser, message: str) -> None:
    """Exit with status 2 and the message, as argparse does for a bad choice."""
    parser.exit(2, f"{parser.prog}: error: {message}\n")


def check_names(parser: argparse.ArgumentParser, args: argparse.Namespace, check_algo: bool = True) -> None:
    """
    Import ``--env-packages``, then check ``--algo``, ``--env`` and ``--env-kwargs``; exit 2 naming the valid choices
    and the closest one.

    :param parser: the entry point's parser
    :param args: its parsed arguments
    :param check_algo: check ``args.algo`` too
    """
    from sb3_marl.common.shaping_discount import with_placeholder_discounts  # filled from the learner's gamma later
    from sb3_marl.registry import UnknownAlgoError, get_algo
    from sb3_marl.vec_env.env_factory import (
        BadEnvKwargsError,
        UnknownEnvError,
        check_env_id,
        check_env_kwargs,
        import_env_packages,
    )

    try:
        import_env_packages(args.env_packages)
        if check_algo:
            get_algo(args.algo)
        check_env_id(args.env)
        check_env_kwargs(args.env, with_placeholder_discounts(args.env, getattr(args, "env_kwargs", None) or {}))
    except (UnknownAlgoError, UnknownEnvError) as err:
        fail(parser, str(err))
    except BadEnvKwargsError as err:
        fail(parser, f"--env-kwargs: {err}")
    except ImportError as err:
        fail(parser, f"--env-packages: {err}")
