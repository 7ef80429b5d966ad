"""The native VecEnv keeps the SuperSuit path's contract and gives identical results for identical seeds and actions."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sb3_marl import make_vec_env
from sb3_marl.vec_env import NativeVecEnv, SuperSuitVecEnv


def assert_infos_equal(native: list[dict[str, Any]], stock: list[dict[str, Any]]) -> None:
    assert len(native) == len(stock)
    for a, b in zip(native, stock, strict=True):
        assert set(a) == set(b)
        for key in a:
            if key == "episode":
                assert {k: v for k, v in a[key].items() if k != "t"} == {k: v for k, v in b[key].items() if k != "t"}
            elif isinstance(a[key], np.ndarray):
                np.testing.assert_array_equal(a[key], b[key])
            else:
                assert a[key] == b[key], key


@pytest.mark.parametrize(
    ("env_id", "env_kwargs"),
    [
        ("DefenseAttack-2v2-v0", {}),
        ("DefenseAttack-5v3-v0", {"time_in_obs": True, "event_bonus": 2.0}),
        ("DefenseAttackTeams-3v2-v0", {"nearest_over": "all"}),
        ("DefenseAttack-6v4-v0", {"action_type": "discrete", "terminate_when_all_stopped": True, "max_cycles": 20}),
    ],
)
def test_native_equals_supersuit_over_three_episodes(env_id: str, env_kwargs: dict[str, Any]) -> None:
    native = make_vec_env(env_id, n_envs=3, seed=7, env_kwargs=env_kwargs)
    stock = make_vec_env(env_id, n_envs=3, seed=7, env_kwargs=env_kwargs, native=False)
    assert isinstance(native, NativeVecEnv) and isinstance(stock, SuperSuitVecEnv)
    assert native.layout == stock.layout
    assert native.observation_space == stock.observation_space and native.action_space == stock.action_space
    np.testing.assert_array_equal(native.reset(), stock.reset())
    rng = np.random.default_rng(0)
    steps = 0
    while native.episode_counts.min() < 3:
        actions = np.stack([native.action_space.sample() for _ in range(native.num_envs)])
        if rng.random() < 0.1:  # some steps all "stop"
            actions = np.zeros_like(actions) if actions.ndim == 2 else np.full_like(actions, 4)
        out_native, out_stock = native.step(actions), stock.step(actions)
        for a, b in zip(out_native[:3], out_stock[:3], strict=True):
            np.testing.assert_array_equal(a, b)
        assert out_native[2].dtype == np.bool_
        assert_infos_equal(out_native[3], out_stock[3])
        steps += 1
        assert steps < 500
    assert native.episode_counts.tolist() == stock.episode_counts.tolist()
    native.close()
    stock.close()


def test_native_is_the_default_for_the_package_envs() -> None:
    env = make_vec_env("DefenseAttack-3v2-v0", n_envs=2)
    assert isinstance(env, NativeVecEnv)
    assert isinstance(make_vec_env("DefenseAttack-3v2-v0", n_envs=2, num_cpus=2), SuperSuitVecEnv)
    with pytest.raises(ValueError, match="native=True does not support"):
        make_vec_env("DefenseAttack-3v2-v0", native=True, pad_observations=True)
    with pytest.raises(ValueError, match="needs an env id with a batched core"):
        make_vec_env("mpe2/simple_spread_v3", native=True)


def test_native_contract_truncation_seeding_and_episode_stats() -> None:
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=4, seed=1)
    first = env.reset()
    again = make_vec_env("DefenseAttack-2v2-v0", n_envs=4, seed=1).reset()
    np.testing.assert_array_equal(first, again)
    copies = env.layout.reshape(first)
    assert len({copies[k].tobytes() for k in range(4)}) == 4  # copy k seeded with seed + k
    zeros = np.zeros((env.num_envs, 5), dtype=np.float32)
    for _ in range(39):
        _, _, dones, _ = env.step(zeros)
        assert not dones.any()
    obs, _, dones, infos = env.step(zeros)
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is True for info in infos)
    assert all(info["terminal_observation"].shape == (16,) for info in infos)
    assert [i for i, info in enumerate(infos) if "episode" in info] == [0, 2, 4, 6]
    assert infos[0]["episode"]["l"] == 40 and "MHR" in infos[0]["episode"]["metrics"]
    assert not np.array_equal(obs, env.layout.reshape(obs)[0:1].repeat(4, 0).reshape(obs.shape))
    env.close()
    env.close()
