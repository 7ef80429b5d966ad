"""MADDPG and the papers' DDPG: save/load, determinism, what the critic and the actor see, learning runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env as make_gym_vec_env

from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.saving import load, save_model
from sb3_marl.teams.learner_options import build_team_model

SMALL = {"learning_starts": 128, "batch_size": 32, "train_freq": 4, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}


def flat_parameters(model: MADDPG) -> np.ndarray:
    return th.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()


@pytest.mark.parametrize("local_critic", [False, True])
def test_save_load_gives_identical_predictions(tmp_path: Path, local_critic: bool) -> None:
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, local_critic=local_critic, seed=0, **SMALL)  # type: ignore[arg-type]
    model.learn(512)
    obs = env.reset()
    expected, _ = model.predict(obs, deterministic=True)
    assert np.allclose(expected.sum(axis=1), 1.0, atol=1e-5)  # actions on the simplex
    path = save_model(model, tmp_path / "maddpg")
    attach: tuple[dict[str, Any], ...] = ({"env": env}, {})
    for kwargs in attach:
        loaded = load(path, device="cpu", **kwargs)
        assert isinstance(loaded, MADDPG) and loaded.local_critic is local_critic and loaded.n_agents == 2
        np.testing.assert_array_equal(flat_parameters(loaded), flat_parameters(model))
        np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], expected, atol=1e-6)
    loaded = load(path, env=env, device="cpu")
    loaded.learn(256, reset_num_timesteps=False)
    assert loaded.num_timesteps > model.num_timesteps


def test_separate_actor_and_critic_layers_save_and_load(tmp_path: Path) -> None:
    """``net_arch: {pi, qf}`` (as SB3's TD3) builds the actor and the critic with their own layers, which a saved
    zip keeps; a mapping with other keys is refused with the fix."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    kwargs = {**SMALL, "policy_kwargs": {"net_arch": {"pi": [24, 8], "qf": [12]}}}
    model = MADDPG("MlpPolicy", env, seed=0, **kwargs)  # type: ignore[arg-type]
    model.learn(256)

    def widths(net: th.nn.Module) -> list[int]:
        return [layer.out_features for layer in net.modules() if isinstance(layer, th.nn.Linear)]

    assert widths(model.policy.actor) == [24, 8, 5] and widths(model.policy.actor_target) == [24, 8, 5]
    assert widths(model.policy.critic) == [12, 1] and widths(model.policy.critic_target) == [12, 1]
    loaded = load(save_model(model, tmp_path / "split"), device="cpu")
    assert isinstance(loaded, MADDPG) and widths(loaded.policy.actor) == [24, 8, 5]
    np.testing.assert_array_equal(flat_parameters(loaded), flat_parameters(model))
    with pytest.raises(ValueError, match=r"exactly the keys pi \(actor\) and qf \(critic\)"):
        MADDPG("MlpPolicy", env, **{**SMALL, "policy_kwargs": {"net_arch": {"pi": [8], "vf": [8]}}})  # type: ignore[arg-type]


def test_same_seed_same_parameters() -> None:
    def run(seed: int) -> np.ndarray:
        env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=seed)
        model = MADDPG("MlpPolicy", env, seed=seed, **SMALL)  # type: ignore[arg-type]
        model.learn(512)
        return flat_parameters(model)

    first, again, other = run(1), run(1), run(2)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_centralized_critic_sees_the_others_and_the_actor_only_itself() -> None:
    env = make_vec_env("DefenseAttack-3v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, **SMALL)  # type: ignore[arg-type]
    model.learn(512)
    obs = th.as_tensor(env.reset().reshape(2, 2, -1))
    actions = th.softmax(th.randn(2, 2, 5), dim=-1)
    q = model.policy.critic(obs, actions)
    changed = actions.clone()
    changed[:, 1] = th.softmax(th.randn(2, 5), dim=-1)  # another agent's action
    assert not th.allclose(model.policy.critic(obs, changed)[:, 0], q[:, 0])
    # the actor: agent 0's action depends on agent 0's observation only
    flat = obs.reshape(4, -1).numpy()
    before = model.predict(flat, deterministic=True)[0]
    perturbed = flat.copy()
    perturbed[1] += 1.0  # agent 1 of copy 0
    after = model.predict(perturbed, deterministic=True)[0]
    np.testing.assert_array_equal(after[[0, 2, 3]], before[[0, 2, 3]])
    assert not np.allclose(after[1], before[1])


def test_local_critic_ignores_the_others() -> None:
    env = make_vec_env("DefenseAttack-3v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, local_critic=True, seed=0, **SMALL)  # type: ignore[arg-type]
    obs = th.as_tensor(env.reset().reshape(2, 2, -1))
    actions = th.softmax(th.randn(2, 2, 5), dim=-1)
    changed = actions.clone()
    changed[:, 1] = th.softmax(th.randn(2, 5), dim=-1)
    assert th.allclose(model.policy.critic(obs, changed)[:, 0], model.policy.critic(obs, actions)[:, 0])


def test_own_action_q_replaces_only_the_own_slot() -> None:
    env = make_vec_env("DefenseAttack-5v3-v0", n_envs=1, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, **SMALL)  # type: ignore[arg-type]
    obs = th.as_tensor(env.reset().reshape(1, 3, -1))
    actions = th.softmax(th.randn(1, 3, 5), dim=-1)
    own = th.softmax(th.randn(1, 3, 5), dim=-1)
    q = model.policy.critic.own_action_q(obs, actions, own)
    for j in range(3):
        joint = actions.clone()
        joint[:, j] = own[:, j]
        assert th.allclose(q[:, j], model.policy.critic(obs, joint)[:, j], atol=1e-6)


@pytest.mark.parametrize(
    "env_id", ["DefenseAttack-2v2-v0", "DefenseAttack-3v2-v0", "DefenseAttack-5v3-v0", "DefenseAttack-6v4-v0"]
)
def test_short_learn_on_every_scenario(env_id: str) -> None:
    env = make_vec_env(env_id, n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, **SMALL)  # type: ignore[arg-type]
    model.learn(1024)
    assert model._n_updates > 0


def test_mpe2_continuous_actions() -> None:
    env = make_vec_env("mpe2/simple_spread_v3", n_envs=2, seed=0, env_kwargs={"continuous_actions": True, "N": 2})
    MADDPG("MlpPolicy", env, seed=0, **SMALL).learn(512)  # type: ignore[arg-type]


def test_plain_gym_env_is_refused_with_a_fix() -> None:
    env = make_gym_vec_env("Pendulum-v1", n_envs=1)
    with pytest.raises(TypeError, match=r"sb3_marl\.make_vec_env"):
        MADDPG("MlpPolicy", env, device="cpu")


def test_critic_warmup_freezes_the_actor_and_not_the_critic() -> None:
    """A critic warm-up (``actor_learning_starts`` past ``learning_starts``): until then only the critic (and its
    target) learn; afterwards the actor learns too. At ``learning_starts`` the run equals one without it; the team
    key ``critic_warmup`` must be >= 0."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, **SMALL)  # type: ignore[arg-type]
    model.actor_learning_starts = model.learning_starts + 512
    actor0 = th.nn.utils.parameters_to_vector(model.policy.actor.parameters()).detach().clone()
    target0 = th.nn.utils.parameters_to_vector(model.policy.actor_target.parameters()).detach().clone()
    critic0 = th.nn.utils.parameters_to_vector(model.policy.critic.parameters()).detach().clone()
    model.learn(512)  # learning_starts 128 + warm-up 512 > 512 agent-steps: critic updates only
    assert model._n_updates > 0
    assert th.equal(th.nn.utils.parameters_to_vector(model.policy.actor.parameters()), actor0)
    assert th.equal(th.nn.utils.parameters_to_vector(model.policy.actor_target.parameters()), target0)
    assert not th.equal(th.nn.utils.parameters_to_vector(model.policy.critic.parameters()), critic0)
    model.learn(512, reset_num_timesteps=False)
    assert not th.equal(th.nn.utils.parameters_to_vector(model.policy.actor.parameters()), actor0)

    def run(warmup: int | None = None) -> np.ndarray:
        other = MADDPG("MlpPolicy", make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0), seed=0, **SMALL)  # type: ignore[arg-type]
        if warmup is not None:
            other.actor_learning_starts = other.learning_starts + warmup
        other.learn(512)
        return flat_parameters(other)

    np.testing.assert_array_equal(run(), run(0))
    with pytest.raises(ValueError, match="critic_warmup"):
        build_team_model(MADDPG, "MlpPolicy", env, {"critic_warmup": -1, **SMALL})
