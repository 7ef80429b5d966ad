"""VDN: learning runs, save/load, seeding, the Q_tot decomposition and its TD target, agent ids, env errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize
from torch.nn import functional as F

from sb3_marl import make_vec_env
from sb3_marl.common import JointReplayBuffer, JointSamples
from sb3_marl.vdn import VDN, MlpPolicy, VDNPolicy
from sb3_marl.vec_env import AgentLayout, MultiAgentVecEnv

DEFENSE = "DefenseAttack-2v2-v0"
SPREAD = "mpe2/simple_spread_v3"
ENV_CASES: dict[str, dict[str, Any]] = {
    DEFENSE: {"action_type": "discrete"},
    SPREAD: {"N": 3, "max_cycles": 25},
}


def build_env(env_id: str = DEFENSE, n_envs: int = 2, seed: int = 0) -> MultiAgentVecEnv:
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=ENV_CASES[env_id])


def build_model(env: VecEnv, seed: int = 0, **overrides: Any) -> VDN:
    kwargs: dict[str, Any] = {
        "learning_starts": 64,
        "buffer_size": 2000,
        "batch_size": 32,
        "target_update_interval": 128,
        "exploration_fraction": 0.5,
        "policy_kwargs": {"net_arch": [16]},
        "seed": seed,
        "device": "cpu",
    }
    kwargs.update(overrides)
    return VDN("MlpPolicy", env, **kwargs)


def parameters(model: VDN) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def assert_same_parameters(first: VDN, second: VDN) -> None:
    a, b = parameters(first), parameters(second)
    assert a.keys() == b.keys()
    for key in a:
        assert th.equal(a[key], b[key]), key


def manual_q(net: Any, obs: th.Tensor, agent: int, n_agents: int) -> th.Tensor:
    """Q-values of one agent, concatenating the one-hot id by hand and calling the MLP directly."""
    one_hot = th.zeros(n_agents)
    one_hot[agent] = 1.0
    return net.q_net(th.cat([obs.float().reshape(-1), one_hot]))


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[VDN, Path]:
    model = build_model(build_env()).learn(256)
    path = tmp_path_factory.mktemp("vdn") / "vdn.zip"
    model.save(path)
    return model, path


# ----------------------------------------------------------------------------------------------- learning
@pytest.mark.parametrize("env_id", list(ENV_CASES))
def test_learn(env_id: str) -> None:
    env = build_env(env_id)
    n_agents = env.layout.n_agents
    model = build_model(env).learn(512)
    assert model.env_layout == "joint"
    assert model.n_agents == n_agents == model.policy.n_agents
    assert isinstance(model.replay_buffer, JointReplayBuffer)
    assert model.replay_buffer.n_agents == n_agents
    assert model._n_updates > 0
    logged = model.logger.name_to_value
    assert np.isfinite(logged["train/loss"]) and np.isfinite(logged["train/q_tot"])
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (env.num_envs,)
    assert all(env.action_space.contains(a) for a in actions)


def test_learn_vec_normalize() -> None:
    """Wrappers forward ``layout``; VecNormalize-ed rewards and observations go through sample_joint."""
    env = VecNormalize(build_env())
    model = build_model(env).learn(256)
    assert model.n_agents == 2 and model._n_updates > 0


# ---------------------------------------------------------------------------------------------- save/load
def test_save_load(trained: tuple[VDN, Path], tmp_path: Path) -> None:
    model, path = trained
    obs = build_env(seed=3).reset()
    expected, _ = model.predict(obs, deterministic=True)

    without_env = VDN.load(path, device="cpu")
    assert without_env.env is None and without_env.n_agents == 2
    assert without_env.policy_kwargs["n_agents"] == 2
    assert_same_parameters(model, without_env)
    np.testing.assert_array_equal(without_env.predict(obs, deterministic=True)[0], expected)

    env = build_env(seed=1)
    with_env = VDN.load(path, env=env, device="cpu")
    assert_same_parameters(model, with_env)
    np.testing.assert_array_equal(with_env.predict(obs, deterministic=True)[0], expected)
    with_env.learn(128, reset_num_timesteps=False)
    assert with_env.num_timesteps > model.num_timesteps

    without_env.set_env(build_env(seed=2))
    without_env.learn(128)

    # the policy alone
    model.policy.save(str(tmp_path / "policy.pth"))
    policy = VDNPolicy.load(str(tmp_path / "policy.pth"), device="cpu")
    assert policy.n_agents == 2 and policy.use_agent_id
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], expected)


def test_load_checks_agents(trained: tuple[VDN, Path]) -> None:
    model, _ = trained

    class ThreeAgents:
        layout = AgentLayout.from_agents(1, ["a_0", "a_1", "a_2"])

    with pytest.raises(ValueError, match="built for 2 agents per copy, the env has 3"):
        model._env_n_agents(ThreeAgents())


# ------------------------------------------------------------------------------------------------ seeding
def test_seed() -> None:
    first = build_model(build_env(seed=0), seed=0).learn(256)
    same = build_model(build_env(seed=0), seed=0).learn(256)
    other = build_model(build_env(seed=0), seed=1).learn(256)
    assert_same_parameters(first, same)
    a, b = parameters(first), parameters(other)
    assert any(not th.equal(a[key], b[key]) for key in a)


# -------------------------------------------------------------------------------------- value decomposition
def test_q_tot_is_sum_of_agent_q_values(trained: tuple[VDN, Path]) -> None:
    model, _ = trained
    batch = model._joint_buffer().sample_joint(16)
    n_agents = model.n_agents
    assert batch.observations.shape == (16, n_agents, 16)

    with th.no_grad():
        q_tot = model.q_tot(batch.observations, batch.actions)
        manual = th.zeros(16, 1)
        for b in range(16):
            for j in range(n_agents):
                action = int(batch.actions[b, j].item())
                manual[b, 0] += manual_q(model.q_net, batch.observations[b, j], j, n_agents)[action]
    assert q_tot.shape == (16, 1)
    th.testing.assert_close(q_tot, manual)


def test_td_target_uses_team_reward(trained: tuple[VDN, Path]) -> None:
    model, _ = trained
    n_agents, batch_size = model.n_agents, 8
    sampled = model._joint_buffer().sample_joint(batch_size)
    rewards = th.arange(batch_size * n_agents, dtype=th.float32).reshape(batch_size, n_agents)
    dones = th.zeros(batch_size, n_agents)
    dones[0, 1] = 1.0  # one agent terminal: the copy's episode ended
    data = sampled._replace(rewards=rewards, dones=dones)

    with th.no_grad():
        next_max = th.zeros(batch_size, 1)
        for b in range(batch_size):
            for j in range(n_agents):
                next_max[b, 0] += manual_q(model.q_net_target, data.next_observations[b, j], j, n_agents).max()
    not_done = th.ones(batch_size, 1)
    not_done[0] = 0.0

    th.testing.assert_close(model.td_target(data), rewards.sum(1, keepdim=True) + model.gamma * not_done * next_max)
    model.team_reward = "mean"
    try:
        th.testing.assert_close(model.td_target(data), rewards.mean(1, keepdim=True) + model.gamma * not_done * next_max)
    finally:
        model.team_reward = "sum"


def test_train_step_uses_q_tot_and_target(monkeypatch: pytest.MonkeyPatch) -> None:
    model = build_model(build_env()).learn(128)
    buffer = model._joint_buffer()
    fixed: JointSamples = buffer.sample_joint(32)
    monkeypatch.setattr(buffer, "sample_joint", lambda batch_size, env=None: fixed)
    with th.no_grad():
        q_tot = model.q_tot(fixed.observations, fixed.actions)
        expected_loss = F.smooth_l1_loss(q_tot, model.td_target(fixed)).item()
    model.train(gradient_steps=1, batch_size=32)
    logged = model.logger.name_to_value
    assert logged["train/loss"] == pytest.approx(expected_loss, rel=1e-5)
    assert logged["train/q_tot"] == pytest.approx(q_tot.mean().item(), rel=1e-5)


def test_invalid_team_reward() -> None:
    with pytest.raises(ValueError, match="team_reward"):
        build_model(build_env(), team_reward="max")


# ------------------------------------------------------------------------------------------------ agent ids
def test_agent_ids(trained: tuple[VDN, Path]) -> None:
    model, _ = trained
    obs = build_env(seed=5).reset()  # (4, 16): copy 0 agents 0, 1, copy 1 agents 0, 1
    implicit, _ = model.predict(obs, deterministic=True)
    explicit, _ = model.predict(obs, deterministic=True, agent_ids=[0, 1, 0, 1])
    np.testing.assert_array_equal(implicit, explicit)
    order = np.array([3, 0, 2, 1])
    permuted, _ = model.predict(obs[order], deterministic=True, agent_ids=order % 2)
    np.testing.assert_array_equal(permuted, implicit[order])
    single, _ = model.predict(obs[1], deterministic=True, agent_ids=1)
    assert single.shape == () and single == implicit[1]
    with pytest.raises(ValueError, match="agent_ids"):
        model.predict(obs[:3], deterministic=True)
    with pytest.raises(ValueError, match=r"agent ids must be in \[0, 2\)"):
        model.predict(obs, deterministic=True, agent_ids=[0, 1, 2, 0])
    # the id changes the input: the same observation as agent 0 and agent 1
    with th.no_grad():
        as_both = model.q_net(th.as_tensor(obs[[0, 0]]), agent_ids=[0, 1])
    assert not th.equal(as_both[0], as_both[1])


def test_without_agent_id() -> None:
    model = build_model(build_env(), policy_kwargs={"net_arch": [16], "use_agent_id": False}).learn(128)
    first_layer = model.q_net.q_net[0]
    assert isinstance(first_layer, th.nn.Linear) and first_layer.in_features == 16
    obs = build_env(seed=5).reset()
    batch, _ = model.predict(obs, deterministic=True)
    single, _ = model.predict(obs[2], deterministic=True)  # no id needed
    assert single == batch[2]


# --------------------------------------------------------------------------------------------------- errors
def test_env_without_layout() -> None:
    with pytest.raises(ValueError, match=r"sb3_marl\.make_vec_env"):
        VDN("MlpPolicy", DummyVecEnv([lambda: gym.make("CartPole-v1")]), device="cpu")
    with pytest.raises(ValueError, match=r"sb3_marl\.make_vec_env"):
        VDN("MlpPolicy", "CartPole-v1", device="cpu")


def test_wrong_components() -> None:
    env = build_env()
    with pytest.raises(TypeError, match="JointReplayBuffer"):
        build_model(env, replay_buffer_class=ReplayBuffer)
    with pytest.raises(ValueError, match="n_agents=3"):
        build_model(env, policy_kwargs={"n_agents": 3})
    assert VDN.policy_aliases == {"MlpPolicy": MlpPolicy} and MlpPolicy is VDNPolicy
