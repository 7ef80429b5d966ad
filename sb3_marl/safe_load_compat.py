"""
The one compatibility step for zips saved by earlier versions of this package: their ``data`` entries are translated
into the attributes of the current algorithm classes before the safe loader checks them (:mod:`sb3_marl.safe_load`).

MADDPG zips saved while its training options were constructor flags hold ``critic_warmup``,
``mask_inactive_agents``, ``see_opponents``, ``bc_policy`` and ``bc_weight`` (or, older, none of them, nor
``n_opponents``): they become ``actor_learning_starts``, ``actor_term_configs`` (:mod:`sb3_marl.maddpg.actor_terms`)
and ``critic_sees_opponents``. MAPPO zips saved before team critics have no ``n_opponents`` nor
``critic_sees_opponents``.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["LEGACY_MADDPG_KEYS", "upgrade_saved_data"]

#: ``data`` keys of MADDPG zips saved before its options left the constructor
LEGACY_MADDPG_KEYS = ("critic_warmup", "mask_inactive_agents", "see_opponents", "bc_policy", "bc_weight")


def upgrade_saved_data(cls: type[BaseAlgorithm], data: dict[str, Any]) -> dict[str, Any]:
    """
    :param cls: the zip's algorithm class
    :param data: its ``data`` member
    :return: the entries as the current class saves them (a new dict; other classes' data unchanged)
    """
    from sb3_marl.maddpg import MADDPG
    from sb3_marl.mappo import MAPPO

    if issubclass(cls, MAPPO):
        return {"n_opponents": 0, "critic_sees_opponents": True, **data}
    if not issubclass(cls, MADDPG):
        return data
    out = {key: value for key, value in data.items() if key not in LEGACY_MADDPG_KEYS}
    legacy = {key: data[key] for key in LEGACY_MADDPG_KEYS if key in data}
    out.setdefault("n_opponents", 0)
    out.setdefault("critic_sees_opponents", bool(legacy.get("see_opponents", True)))
    if "actor_term_configs" not in out:
        terms: list[dict[str, Any]] = []
        if legacy.get("mask_inactive_agents"):
            terms.append({"kind": "active_agents"})
        if legacy.get("bc_policy") is not None:
            terms.append({"kind": "q_filtered_cloning", "policy": legacy["bc_policy"], "weight": legacy.get("bc_weight", 1.0)})
        out["actor_term_configs"] = terms
    if "actor_learning_starts" not in out:
        warmup = legacy.get("critic_warmup", 0)
        starts = out.get("learning_starts", 0)
        out["actor_learning_starts"] = starts + warmup if isinstance(starts, int) and isinstance(warmup, int) else starts
    return out
