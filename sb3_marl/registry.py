"""The algorithms the CLI knows, by ``--algo`` name (rl-zoo3's names, plus sb3-contrib's MaskablePPO)."""

from __future__ import annotations

import difflib

from rl_zoo3.utils import ALGOS as ZOO_ALGOS
from sb3_contrib import MaskablePPO
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_marl.avwppo import AVWPPO
from sb3_marl.maddpg import MADDPG
from sb3_marl.mappo import MAPPO
from sb3_marl.vdn import VDN
from sb3_marl.vec_env.layout import EnvLayout

#: ``--algo`` name -> class. This is rl-zoo3's own table, extended in place: its ExperimentManager builds models
#: from it, so registering here is what makes ``train.py --algo <name>`` work.
ALGOS: dict[str, type[BaseAlgorithm]] = ZOO_ALGOS
ALGOS.setdefault("ppo_mask", MaskablePPO)
ALGOS.setdefault("maddpg", MADDPG)
ALGOS.setdefault("mappo", MAPPO)
ALGOS.setdefault("vdn", VDN)
ALGOS.setdefault("avwppo", AVWPPO)

#: The ``--algo`` value of team training (one model per team, ``sb3_marl.teams``): not a class of ``ALGOS`` but the
#: name of its runs' folder (``logs/teams/``, ``trained_agents/teams/``) and of its checkpoints' manifest.
TEAMS_ALGO = "teams"

#: How each algorithm uses the multi-agent VecEnv (DESIGN section 3): ``"shared"`` = one slot per agent,
#: parameter sharing; ``"joint"`` = centralized critic / value decomposition over a copy's agents.
ENV_LAYOUTS: dict[str, EnvLayout] = {name: getattr(cls, "env_layout", "shared") for name, cls in ALGOS.items()}

#: Algorithms tested on the multi-agent VecEnv (the others come with rl-zoo3 and are not covered here).
TESTED_ALGOS = ("a2c", "ddpg", "dqn", "ppo", "ppo_lstm", "ppo_mask", "qrdqn", "sac", "td3", "tqc")


class UnknownAlgoError(KeyError):
    """An ``--algo`` name that is not registered."""

    def __str__(self) -> str:
        return str(self.args[0])


def get_algo(name: str) -> type[BaseAlgorithm]:
    """
    :param name: ``--algo`` name
    :return: the algorithm class
    :raises UnknownAlgoError: listing the valid names and the closest one
    """
    try:
        return ALGOS[name]
    except KeyError:
        close = difflib.get_close_matches(name.lower(), list(ALGOS), n=1, cutoff=0.3)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise UnknownAlgoError(f"unknown algo {name!r}.{hint} Valid algos: {', '.join(sorted(ALGOS))}") from None


def algo_name(model_or_class: BaseAlgorithm | type[BaseAlgorithm]) -> str:
    """:return: the ``--algo`` name of a model or class"""
    cls = model_or_class if isinstance(model_or_class, type) else type(model_or_class)
    for name, registered in ALGOS.items():
        if registered is cls:
            return name
    for name, registered in ALGOS.items():
        if issubclass(cls, registered):
            return name
    raise UnknownAlgoError(f"{cls.__name__} is not a registered algorithm ({', '.join(sorted(ALGOS))})")


#: Action spaces per algorithm (SB3 sets ``supported_action_spaces`` only on instances).
CONTINUOUS_ONLY = frozenset({"ddpg", "td3", "sac", "tqc", "crossq", "maddpg"})
DISCRETE_ONLY = frozenset({"dqn", "qrdqn", "ppo_mask", "vdn"})


def needs_continuous_actions(algo: str) -> bool:
    """:return: whether the algorithm only supports Box actions (DDPG, TD3, SAC, TQC, CrossQ)"""
    get_algo(algo)
    return algo in CONTINUOUS_ONLY
