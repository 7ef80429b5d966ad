"""
Optuna search spaces of the package's algorithms, registered in rl-zoo3's tables.

rl-zoo3's ``ExperimentManager.objective`` samples with ``HYPERPARAMS_SAMPLER[algo]`` and ``--trial-id`` rebuilds a
trial's hyperparameters with ``HYPERPARAMS_CONVERTER[algo]``; both are plain dicts in ``rl_zoo3.hyperparams_opt``,
extended here in place (as :mod:`sb3_marl.registry` does for ``ALGOS``), so ``train.py --optimize --algo maddpg``
works. MAPPO shares PPO's space and VDN shares DQN's (same constructor arguments); MADDPG gets its own.
"""

from __future__ import annotations

from typing import Any

import optuna
from rl_zoo3.hyperparams_opt import (
    HYPERPARAMS_CONVERTER,
    HYPERPARAMS_SAMPLER,
    convert_offpolicy_params,
    convert_onpolicy_params,
    sample_dqn_params,
    sample_ppo_params,
)
from torch import nn

#: MADDPG's layer choices (shared actor and centralized critic get the same layers).
MADDPG_NET_ARCH: dict[str, list[int]] = {"small": [64, 64], "medium": [128, 128], "big": [256, 256]}
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}


def convert_maddpg_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    :param sampled_params: the params of a MADDPG trial (``trial.params``)
    :return: MADDPG hyperparameters
    """
    params = dict(sampled_params)
    hyperparams: dict[str, Any] = {
        "gamma": 1 - params.pop("one_minus_gamma"),
        "batch_size": 2 ** params.pop("batch_size_pow"),
        "policy_kwargs": {
            "net_arch": list(MADDPG_NET_ARCH[params.pop("net_arch")]),
            "activation_fn": ACTIVATIONS[params.pop("activation_fn")],
        },
    }
    hyperparams.update(params)  # learning_rate, tau, train_freq
    return hyperparams


def sample_maddpg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    MADDPG's search space, around the papers' values (lr 0.01, gamma 0.95, batch 1024, tau 0.01, update every
    100 env steps).

    :param trial: the Optuna trial
    :param n_actions: size of a Box action (unused: MADDPG explores with Gumbel-softmax, not action noise)
    :param n_envs: env copies (unused)
    :param additional_args: rl-zoo3's extra arguments (unused)
    :return: MADDPG hyperparameters
    """
    sampled: dict[str, Any] = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.01, 0.2, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-2, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 11),
        "tau": trial.suggest_float("tau", 1e-3, 0.1, log=True),
        "train_freq": trial.suggest_categorical("train_freq", [1, 10, 50, 100]),
        "net_arch": trial.suggest_categorical("net_arch", list(MADDPG_NET_ARCH)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(ACTIVATIONS)),
    }
    trial.set_user_attr("gamma", 1 - sampled["one_minus_gamma"])
    trial.set_user_attr("batch_size", 2 ** sampled["batch_size_pow"])
    return convert_maddpg_params(sampled)


HYPERPARAMS_SAMPLER.setdefault("maddpg", sample_maddpg_params)
HYPERPARAMS_SAMPLER.setdefault("mappo", sample_ppo_params)
HYPERPARAMS_SAMPLER.setdefault("vdn", sample_dqn_params)
HYPERPARAMS_CONVERTER.setdefault("maddpg", convert_maddpg_params)
HYPERPARAMS_CONVERTER.setdefault("mappo", convert_onpolicy_params)
HYPERPARAMS_CONVERTER.setdefault("vdn", convert_offpolicy_params)


def to_plain(value: Any) -> Any:
    """
    :param value: converted hyperparameters (torch classes inside ``policy_kwargs``)
    :return: the same as plain data, torch classes by name (``nn.ReLU``), as a config file writes them
    """
    if isinstance(value, dict):
        return {key: to_plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(item) for item in value]
    if isinstance(value, type) and issubclass(value, nn.Module):
        return f"nn.{value.__name__}"
    return value
