"""
Run records of Table 3 made before a recipe part took its current form, read as runs of today's rows.

The grid finds a run by its folder (``teams_<row>_<scenario>_s<seed>`` holding a ``result.json``), never by the
overrides it recorded, so no committed run is trained again because a part now writes other overrides. This module is
the one place that says which recorded overrides a part writes otherwise today (:data:`FORMER_OVERRIDES`), and how
the runs made with them differ, which the report notes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FORMER_OVERRIDES", "FormerOverride", "current_overrides", "former_notes"]


@dataclass(frozen=True)
class FormerOverride:
    """
    :param key: the recorded ``-params`` key (``<team>.<key>``)
    :param value: its recorded value
    :param now: the overrides the part writes instead
    :param difference: how a run made with the former override differs from one made with ``now`` (empty: the very
        same run, e.g. a key's former name)
    """

    key: str
    value: Any
    now: Mapping[str, Any] = field(default_factory=dict)
    difference: str = ""

    def held_by(self, recorded: Mapping[str, Any]) -> bool:
        """:return: whether a record's ``hyperparams`` hold this override"""
        return self.key in recorded and recorded[self.key] == self.value and type(recorded[self.key]) is type(self.value)


#: The former overrides of the committed records: the frozen defenders (``_br`` rows, before the trainer's ``frozen``
#: mode) and the opponent-blind critic of the fully warm ones (``_fw`` rows, under the key's former name).
FORMER_OVERRIDES: tuple[FormerOverride, ...] = (
    FormerOverride(
        "defender.critic_warmup",
        10**12,
        {"defender.frozen": True},
        "their defenders' copied actor was held by a critic warm-up longer than the run (`critic_warmup: 10**12`): "
        "the same fixed actor, but their critic learned (unused) and they played uniform random actions for their "
        "first `learning_starts` agent-steps",
    ),
    FormerOverride("defender.see_opponents", False, {"defender.critic_sees_opponents": False}),
)


def current_overrides(recorded: Mapping[str, Any]) -> dict[str, Any]:
    """
    :param recorded: a record's ``hyperparams``
    :return: the same overrides as today's rows write them (:data:`FORMER_OVERRIDES` replaced, in place)
    """
    out: dict[str, Any] = {}
    for key, value in recorded.items():
        former = next((f for f in FORMER_OVERRIDES if f.key == key and f.held_by(recorded)), None)
        out.update(former.now if former is not None else {key: value})
    return out


def former_notes(results: Sequence[Mapping[str, Any]]) -> list[str]:
    """
    :param results: ``result.json`` of team runs
    :return: one note per former override that some of them hold and that changed the run: which runs, and how
    """
    notes = []
    for former in FORMER_OVERRIDES:
        held = [r for r in results if former.difference and former.held_by(r.get("hyperparams") or {})]
        if held:
            rows = dict.fromkeys(str(r["paper_name"]) for r in held)  # in the order of the runs
            now = ", ".join(f"`{key}: {json.dumps(value)}`" for key, value in former.now.items())
            notes.append(
                f"{len(held)} run(s) here (of {', '.join(f'`{row}`' for row in rows)}) predate {now}: {former.difference}."
            )
    return notes
