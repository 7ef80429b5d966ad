"""``make_vec_env``: a PettingZoo ParallelEnv (id or factory) as a multi-agent SB3 VecEnv."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, Literal, overload

from pettingzoo.utils.env import ParallelEnv

from sb3_marl.vec_env.base import MultiAgentVecEnv
from sb3_marl.vec_env.check_nan import VecCheckNanAgents
from sb3_marl.vec_env.env_factory import env_factory
from sb3_marl.vec_env.native_vec_env import NativeVecEnv, native_env_class
from sb3_marl.vec_env.supersuit_vec_env import SuperSuitVecEnv


@overload
def make_vec_env(
    env: str | Callable[[], ParallelEnv],
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    num_cpus: int = 0,
    pad_observations: bool = False,
    agent_indicator: str | None = None,
    agent_death: str = "error",
    learners: Iterable[str] | None = None,
    monitor_dir: str | None = None,
    native: bool | None = None,
    check_nan: Literal[False] = False,
) -> MultiAgentVecEnv: ...


@overload
def make_vec_env(
    env: str | Callable[[], ParallelEnv],
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    num_cpus: int = 0,
    pad_observations: bool = False,
    agent_indicator: str | None = None,
    agent_death: str = "error",
    learners: Iterable[str] | None = None,
    monitor_dir: str | None = None,
    native: bool | None = None,
    check_nan: Literal[True] = ...,
) -> VecCheckNanAgents: ...


@overload
def make_vec_env(
    env: str | Callable[[], ParallelEnv],
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    num_cpus: int = 0,
    pad_observations: bool = False,
    agent_indicator: str | None = None,
    agent_death: str = "error",
    learners: Iterable[str] | None = None,
    monitor_dir: str | None = None,
    native: bool | None = None,
    check_nan: bool = ...,
) -> MultiAgentVecEnv | VecCheckNanAgents: ...


def make_vec_env(
    env: str | Callable[[], ParallelEnv],
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    num_cpus: int = 0,
    pad_observations: bool = False,
    agent_indicator: str | None = None,
    agent_death: str = "error",
    learners: Iterable[str] | None = None,
    monitor_dir: str | None = None,
    native: bool | None = None,
    check_nan: bool = False,
) -> MultiAgentVecEnv | VecCheckNanAgents:
    """
    Build a multi-agent VecEnv with one slot per agent of each copy (parameter sharing).

    ``num_envs`` of the result is ``n_envs * n_agents``; its ``layout`` attribute (an ``AgentLayout``) says which
    slot holds which agent of which copy.

    :param env: a registered env id (``"mpe2/simple_spread_v3"``) or a zero-argument factory returning a ParallelEnv
    :param n_envs: number of copies of the env (rl-zoo's ``n_envs``)
    :param seed: base seed: copy ``k`` resets with ``seed + k`` at the first ``reset()``
    :param env_kwargs: keyword arguments of the env (with an env id)
    :param num_cpus: worker processes for the copies (0: in-process)
    :param pad_observations: zero-pad heterogeneous Box observations
    :param agent_indicator: ``None``, ``"id"`` or ``"type"``: append a one-hot of the agent index or of its team
    :param agent_death: ``"error"`` or ``"mask"`` (keep the slots of agents that leave the game, reported dead)
    :param learners: agent or team names that learn (``None``: all agents)
    :param monitor_dir: folder for a ``monitor.csv`` with one row per copy episode
    :param native: step the copies with the env's batched core (``None``: whenever the env id has one and no
        SuperSuit-only option is asked for; ``False``: SuperSuit's converters)
    :param check_nan: stop on the first NaN or inf, naming the copy, agent and step
    :return: the VecEnv
    """
    factory = env_factory(env, env_kwargs)
    vec_env: MultiAgentVecEnv
    if _use_native(env, native, num_cpus, pad_observations, agent_indicator, agent_death):
        vec_env = NativeVecEnv(str(env), n_copies=n_envs, env_kwargs=env_kwargs, learners=learners, monitor_dir=monitor_dir)
    else:
        vec_env = SuperSuitVecEnv(
            factory,
            n_copies=n_envs,
            num_cpus=num_cpus,
            pad_observations=pad_observations,
            agent_indicator=agent_indicator,
            agent_death=agent_death,
            learners=learners,
            monitor_dir=monitor_dir,
            env_id=env if isinstance(env, str) else getattr(factory, "__name__", type(factory).__name__),
        )
    # What a saved zip records to rebuild or check the scenario (sb3_marl.saving).
    vec_env.scenario = {
        "env_id": env if isinstance(env, str) else None,
        "env_kwargs": dict(env_kwargs or {}),
        "vec_env_kwargs": {
            "pad_observations": pad_observations,
            "agent_indicator": agent_indicator,
            "agent_death": agent_death,
        },
    }
    if seed is not None:
        vec_env.seed(seed)
    if check_nan:
        return VecCheckNanAgents(vec_env)
    return vec_env


def _use_native(
    env: str | Callable[[], ParallelEnv],
    native: bool | None,
    num_cpus: int,
    pad_observations: bool,
    agent_indicator: str | None,
    agent_death: str,
) -> bool:
    """Native when the env id has a batched core, unless SuperSuit is asked for (or needed by an option)."""
    if native is False:
        return False
    has_core = isinstance(env, str) and native_env_class(env) is not None
    supersuit_only = {
        "num_cpus": num_cpus > 1,
        "pad_observations": pad_observations,
        "agent_indicator": agent_indicator is not None,
        "agent_death": agent_death != "error",
    }
    if native is None:
        return has_core and not any(supersuit_only.values())
    if not has_core:
        raise ValueError(f"native=True needs an env id with a batched core; {env!r} has none")
    asked = [name for name, used in supersuit_only.items() if used]
    if asked:
        raise ValueError(f"native=True does not support {asked} (SuperSuit-path options): drop them or pass native=False")
    return True
