"""MAPPO: learning runs, save/load, seeding, and that the critic (only) sees the whole copy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env as make_gym_vec_env

from sb3_marl import make_vec_env
from sb3_marl.mappo import MAPPO, JointObservationWrapper, MAPPOPolicy, joint_observations
from sb3_marl.vec_env import MultiAgentVecEnv

ENV_IDS = ["DefenseAttack-2v2-v0", "mpe2/simple_spread_v3"]
SMALL: dict[str, Any] = {
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 2,
    "policy_kwargs": {"net_arch": [16]},
    "device": "cpu",
}


def make_env(env_id: str = "DefenseAttack-2v2-v0", copies: int = 2, seed: int = 0) -> MultiAgentVecEnv:
    return make_vec_env(env_id, n_envs=copies, seed=seed)


def make_model(env: MultiAgentVecEnv, seed: int = 0) -> MAPPO:
    return MAPPO("MlpPolicy", env, seed=seed, **SMALL)


def rollout_steps(env: MultiAgentVecEnv, iterations: int = 2) -> int:
    """Timesteps of ``iterations`` rollouts (``n_steps`` per slot), enough to cross an episode end (time-out)."""
    return iterations * int(SMALL["n_steps"]) * env.num_envs


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_learn(env_id: str) -> None:
    env = make_env(env_id)
    n, d = env.layout.n_agents, int(env.observation_space.shape[0])  # type: ignore[index]
    model = make_model(env).learn(rollout_steps(env))
    assert model.num_timesteps == rollout_steps(env)
    assert model.n_agents == n
    assert model.observation_space == env.observation_space  # the model stays per-agent; the buffer holds joint rows
    assert model.rollout_buffer.observations.shape[-1] == d + n * d + n
    assert model.get_env() is env
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape[0] == env.num_envs


def test_joint_observations_layout() -> None:
    obs = np.arange(2 * 3 * 2, dtype=np.float32).reshape(6, 2)  # 2 copies x 3 agents, d = 2
    rows = joint_observations(obs, n_agents=3)
    assert rows.shape == (6, 2 + 3 * 2 + 3)
    np.testing.assert_array_equal(rows[:, :2], obs)
    for slot in range(6):
        copy, agent = divmod(slot, 3)
        np.testing.assert_array_equal(rows[slot, 2:8], obs[copy * 3 : copy * 3 + 3].ravel())
        np.testing.assert_array_equal(rows[slot, 8:], np.eye(3)[agent])
    with pytest.raises(ValueError, match="multiple of"):
        joint_observations(obs[:5], n_agents=3)


def test_wrapper_terminal_observation_is_joint() -> None:
    env = make_env("mpe2/simple_spread_v3")
    wrapped = JointObservationWrapper(env)
    n, d = env.layout.n_agents, int(env.observation_space.shape[0])  # type: ignore[index]
    assert wrapped.reset().shape == (env.num_envs, d + n * d + n)
    actions = np.zeros(env.num_envs, dtype=np.int64)
    for _ in range(100):
        _, _, dones, infos = wrapped.step(actions)
        if dones.any():
            break
    assert dones.all(), "simple_spread copies end together (max_cycles)"
    rows = np.stack([info["terminal_observation"] for info in infos])
    own = rows[:, :d]
    np.testing.assert_array_equal(rows, joint_observations(own, n))
    assert all(info["TimeLimit.truncated"] for info in infos)


def test_save_load(tmp_path: Path) -> None:
    env = make_env()
    model = make_model(env).learn(rollout_steps(env, 1))
    obs = env.reset()
    rows = th.as_tensor(joint_observations(obs, env.layout.n_agents))
    actions, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        values = model.policy.predict_values(rows)
    model.save(tmp_path / "mappo.zip")

    for loaded_env in (None, env):
        loaded = MAPPO.load(tmp_path / "mappo.zip", env=loaded_env, device="cpu")
        assert isinstance(loaded.policy, MAPPOPolicy)
        assert loaded.n_agents == env.layout.n_agents
        assert loaded.policy_kwargs == SMALL["policy_kwargs"]  # n_agents is the model's, not the user's kwargs
        np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions, atol=1e-6)
        np.testing.assert_allclose(loaded.predict(obs[1], deterministic=True)[0], actions[1], atol=1e-6)
        with th.no_grad():
            th.testing.assert_close(loaded.policy.predict_values(rows), values)
        params, loaded_params = model.get_parameters(), loaded.get_parameters()
        assert params.keys() == loaded_params.keys() == {"policy", "policy.optimizer"}
        for name, tensor in params["policy"].items():
            th.testing.assert_close(loaded_params["policy"][name], tensor)

    loaded = MAPPO.load(tmp_path / "mappo.zip", env=None, device="cpu")
    loaded.set_env(env)
    loaded.learn(rollout_steps(env, 1), reset_num_timesteps=False)
    assert loaded.num_timesteps == 2 * rollout_steps(env, 1)

    model.policy.save(str(tmp_path / "policy.pth"))
    policy = MAPPOPolicy.load(str(tmp_path / "policy.pth"), device="cpu")
    assert policy.n_agents == env.layout.n_agents
    np.testing.assert_allclose(policy.predict(obs, deterministic=True)[0], actions, atol=1e-6)


def test_other_agent_count_is_an_error(tmp_path: Path) -> None:
    env = make_env("DefenseAttack-2v2-v0")  # 2 defenders
    model = make_model(env)
    model.save(tmp_path / "mappo.zip")
    teams = make_env("DefenseAttackTeams-2v2-v0")  # same per-agent spaces, 4 agents per copy: a wider critic input
    assert teams.observation_space == env.observation_space and teams.layout.n_agents == 4
    with pytest.raises(ValueError, match="critic reads 2 agents per copy, the env has 4"):
        MAPPO.load(tmp_path / "mappo.zip", env=teams, device="cpu")
    with pytest.raises(ValueError, match="critic reads 2 agents per copy, the env has 4"):
        model.set_env(teams)


def test_seeding() -> None:
    def trained(seed: int) -> dict[str, th.Tensor]:
        env = make_env(seed=seed)
        return make_model(env, seed=seed).learn(rollout_steps(env, 1)).policy.state_dict()

    first, same, other = trained(0), trained(0), trained(1)
    assert all(th.equal(first[k], same[k]) for k in first)
    assert not all(th.equal(first[k], other[k]) for k in first)


def test_critic_sees_copy_actor_sees_own() -> None:
    env = make_env("mpe2/simple_spread_v3")  # 2 copies x 3 agents
    model = make_model(env)
    n = env.layout.n_agents
    obs = env.reset()
    agent = env.layout.slot(copy=0, agent=1)
    same_copy = env.layout.slot(copy=0, agent=2)
    other_copy = env.layout.slot(copy=1, agent=1)

    def act_and_value(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = th.as_tensor(joint_observations(observations, n))
        with th.no_grad():
            actions, values, _ = model.policy(rows, deterministic=True)  # the rollout path: actor and critic together
        return actions.numpy(), values.flatten().numpy()

    actions, values = act_and_value(obs)
    own_actions, _ = model.predict(obs, deterministic=True)  # deployment: own observations only
    np.testing.assert_array_equal(actions, own_actions)

    teammate = obs.copy()
    teammate[same_copy] += 1.0
    actions_t, values_t = act_and_value(teammate)
    assert abs(values_t[agent] - values[agent]) > 1e-6
    assert actions_t[agent] == actions[agent]
    assert model.predict(teammate, deterministic=True)[0][agent] == own_actions[agent]

    stranger = obs.copy()
    stranger[other_copy] += 1.0
    actions_s, values_s = act_and_value(stranger)
    assert values_s[agent] == values[agent]
    assert actions_s[agent] == actions[agent]

    with pytest.raises(ValueError, match="joint_observations"):
        model.policy.predict_values(th.as_tensor(obs))  # one agent's observation is not enough for the critic


def test_env_without_layout() -> None:
    env = make_gym_vec_env("CartPole-v1", n_envs=2, seed=0)
    with pytest.raises(ValueError, match=r"sb3_marl\.make_vec_env"):
        MAPPO("MlpPolicy", env, **SMALL)
