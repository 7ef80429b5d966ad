"""
PettingZoo environments of sb3-marl, registered in PettingZoo's registry on import.

``import envs`` makes ``pettingzoo.make("parallel", "<id>")`` build every id listed here. It also registers the
mpe2 scenarios under the ``mpe2/`` namespace (mpe2 does not register itself), so ``mpe2/simple_spread_v3`` works
everywhere an env id is taken. This package never imports ``sb3_marl``.
"""

from envs.registration import (
    DEFENSE_SCENARIOS,
    MPE2_SCENARIOS,
    ODOR_SOURCE_SCENARIOS,
    WAREHOUSE_SCENARIOS,
    defense_attack_ids,
    register_envs,
    warehouse_ids,
)

register_envs()

__all__ = [
    "DEFENSE_SCENARIOS",
    "MPE2_SCENARIOS",
    "ODOR_SOURCE_SCENARIOS",
    "WAREHOUSE_SCENARIOS",
    "defense_attack_ids",
    "register_envs",
    "warehouse_ids",
]
