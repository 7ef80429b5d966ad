"""Every tested algorithm on every mpe2 case: train 256 steps, save, load, same predictions, learn again."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from sb3_contrib import MaskablePPO
from stable_baselines3 import PPO

from sb3_marl import make_vec_env
from sb3_marl.registry import TESTED_ALGOS, get_algo, needs_continuous_actions
from sb3_marl.saving import ScenarioMismatchError, load, read_metadata, save_model

ENV_CASES: dict[str, dict[str, Any]] = {
    "mpe2/simple_spread_v3": {"env_kwargs": {"N": 2, "max_cycles": 25}},
    "mpe2/simple_tag_v3": {
        "env_kwargs": {"num_good": 1, "num_adversaries": 2, "num_obstacles": 0, "max_cycles": 25},
        "pad_observations": True,
        "agent_indicator": "type",
    },
}
ON_POLICY = {"a2c", "ppo", "ppo_lstm", "ppo_mask"}
VALID_PAIRS = [(algo, env_id) for algo in TESTED_ALGOS for env_id in ENV_CASES]


def build_env(algo: str, env_id: str, n_envs: int = 2, seed: int = 0, **overrides: Any) -> Any:
    case = {**ENV_CASES[env_id]}
    env_kwargs = {**case.pop("env_kwargs"), **overrides}
    if needs_continuous_actions(algo):
        env_kwargs["continuous_actions"] = True
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, **case)


def small_kwargs(algo: str) -> dict[str, Any]:
    kwargs: dict[str, Any] = {"seed": 0, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}
    if algo in ON_POLICY:
        kwargs["n_steps"] = 32
        if algo != "a2c":
            kwargs.update(batch_size=32, n_epochs=2)
    else:
        kwargs.update(learning_starts=64, buffer_size=2000, batch_size=32)
    if algo == "ppo_lstm":
        kwargs["policy_kwargs"] = {"net_arch": [16], "lstm_hidden_size": 8}
    return kwargs


def policy_name(algo: str) -> str:
    return "MlpLstmPolicy" if algo == "ppo_lstm" else "MlpPolicy"


def predict(model: Any, obs: np.ndarray) -> np.ndarray:
    if isinstance(model, MaskablePPO):
        return model.predict(obs, deterministic=True, action_masks=np.ones((len(obs), 5), dtype=bool))[0]
    return model.predict(obs, deterministic=True)[0]


def flat_parameters(model: Any) -> np.ndarray:
    return th.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()


@pytest.mark.parametrize(("algo", "env_id"), VALID_PAIRS)
def test_train_save_load(tmp_path: Path, algo: str, env_id: str) -> None:
    env = build_env(algo, env_id)
    model = get_algo(algo)(policy_name(algo), env, **small_kwargs(algo))
    model.learn(256)
    assert model.num_timesteps >= 256
    obs = env.reset()
    expected = predict(model, obs)
    path = save_model(model, tmp_path / "model")
    metadata = read_metadata(path)
    assert metadata is not None and metadata["algo"] == algo and metadata["env_id"] == env_id
    assert metadata["n_agents"] == env.layout.n_agents and metadata["layout"]["agents"] == list(env.layout.agents)

    loaded = load(path, env=env, device="cpu")
    assert type(loaded) is type(model)
    np.testing.assert_array_equal(flat_parameters(loaded), flat_parameters(model))
    np.testing.assert_allclose(predict(loaded, obs), expected, atol=1e-5)
    without_env = load(path, device="cpu")
    np.testing.assert_allclose(predict(without_env, obs), expected, atol=1e-5)
    loaded.learn(128, reset_num_timesteps=False)
    assert loaded.num_timesteps > model.num_timesteps
    env.close()


@pytest.mark.parametrize("algo", TESTED_ALGOS)
def test_seeded_training_is_deterministic(algo: str) -> None:
    def run(seed: int) -> np.ndarray:
        env = build_env(algo, "mpe2/simple_spread_v3", seed=seed)
        kwargs = {**small_kwargs(algo), "seed": seed}
        model = get_algo(algo)(policy_name(algo), env, **kwargs)
        model.learn(256)
        env.close()
        return flat_parameters(model)

    first, again, other = run(1), run(1), run(2)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_load_into_another_agent_count_names_both_scenarios(tmp_path: Path) -> None:
    env = make_vec_env("mpe2/simple_spread_v3", n_envs=1, seed=0, env_kwargs={"N": 3})
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, device="cpu")
    path = save_model(model, tmp_path / "ppo_n3")
    other = make_vec_env("mpe2/simple_spread_v3", n_envs=1, seed=0, env_kwargs={"N": 4})
    with pytest.raises(ScenarioMismatchError) as err:
        load(path, env=other, device="cpu")
    message = str(err.value)
    assert "model trained on mpe2/simple_spread_v3 with env_kwargs {'N': 3} (3 agents, obs shape (18,)" in message
    assert "this env is mpe2/simple_spread_v3 with env_kwargs {'N': 4} (4 agents, obs shape (24,)" in message
    env.close()
    other.close()


def test_load_into_more_copies(tmp_path: Path) -> None:
    env = make_vec_env("mpe2/simple_spread_v3", n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, device="cpu")
    path = save_model(model, tmp_path / "ppo")
    bigger = make_vec_env("mpe2/simple_spread_v3", n_envs=5, seed=0)
    loaded = load(path, env=bigger, device="cpu")
    assert loaded.n_envs == 15
    loaded.learn(32 * 15, reset_num_timesteps=False)
    env.close()
    bigger.close()
