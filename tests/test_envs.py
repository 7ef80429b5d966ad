"""PettingZoo's own API and seed tests on every env id the ``envs`` package registers."""

from __future__ import annotations

import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs
from sb3_marl.vec_env import AgentSlotsWrapper

REGISTERED = [f"mpe2/{name}" for name in envs.MPE2_SCENARIOS] + sorted(envs.defense_attack_ids())


def test_import_registers_every_id() -> None:
    for env_id in REGISTERED:
        assert pettingzoo.spec("parallel", env_id) is not None
    envs.register_envs()  # a second registration is a no-op (no override warning)


@pytest.mark.parametrize("env_id", REGISTERED)
def test_parallel_api(env_id: str) -> None:
    parallel_api_test(pettingzoo.make("parallel", env_id), num_cycles=200)


@pytest.mark.parametrize("env_id", REGISTERED)
def test_parallel_seed(env_id: str) -> None:
    parallel_seed_test(lambda: pettingzoo.make("parallel", env_id), num_cycles=50)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pad_observations": True, "agent_indicator": "type"},
        {"pad_observations": True, "agent_indicator": "id", "agent_death": "mask"},
    ],
)
def test_agent_slots_wrapper_is_a_valid_parallel_env(kwargs: dict) -> None:
    def make() -> AgentSlotsWrapper:
        return AgentSlotsWrapper(pettingzoo.make("parallel", "mpe2/simple_tag_v3"), **kwargs)

    parallel_api_test(make(), num_cycles=100)
    parallel_seed_test(make, num_cycles=50)
