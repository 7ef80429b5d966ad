"""ONNX export of the per-agent actor: onnxruntime gives ``model.predict(obs, deterministic=True)``'s actions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sb3_contrib import MaskablePPO, RecurrentPPO
from stable_baselines3 import A2C, DQN, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl import make_vec_env
from sb3_marl.cli.export import main
from sb3_marl.export import ExportError, export_onnx, metadata_path
from sb3_marl.saving import save_model

ort = pytest.importorskip("onnxruntime")

ROOT = Path(__file__).resolve().parents[1]
SPREAD = "mpe2/simple_spread_v3"
DEFENSE = "DefenseAttack-2v2-v0"
OFF_POLICY: dict[str, Any] = {"learning_starts": 32, "batch_size": 32, "buffer_size": 1000}
ON_POLICY: dict[str, Any] = {"n_steps": 16, "batch_size": 32}


def small() -> dict[str, Any]:
    """Fresh keyword arguments each time: SB3 adds entries to the ``policy_kwargs`` dict it is given."""
    return {"device": "cpu", "seed": 0, "policy_kwargs": {"net_arch": [16]}}


def env_kwargs(env_id: str, continuous: bool = False) -> dict[str, Any]:
    if env_id == SPREAD:
        return {"N": 2, "continuous_actions": True} if continuous else {"N": 2}
    return {}


def make_env(env_id: str, continuous: bool = False) -> VecEnv:
    return make_vec_env(env_id, n_envs=2, seed=0, env_kwargs=env_kwargs(env_id, continuous))


def onnx_actions(path: Path, obs: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {"obs": obs.astype(np.float32)})[0]


def assert_same_actions(model: BaseAlgorithm, path: Path, env: VecEnv, n_steps: int = 5) -> None:
    """Run the VecEnv with the model's actions; at every step the ONNX actions must equal predict's."""
    obs = env.reset()
    for _ in range(n_steps):
        assert isinstance(obs, np.ndarray)
        expected, _ = model.predict(obs, deterministic=True)
        actual = onnx_actions(path, obs)
        assert actual.shape == expected.shape and actual.dtype == expected.dtype
        if np.issubdtype(expected.dtype, np.integer):
            np.testing.assert_array_equal(actual, expected)
        else:
            np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-5)
        obs = env.step(expected)[0]
    assert isinstance(obs, np.ndarray)
    single = obs[:1]  # dynamic batch axis: one agent's observation
    np.testing.assert_allclose(onnx_actions(path, single), model.predict(single, deterministic=True)[0], rtol=0, atol=1e-5)


CASES: dict[str, tuple[type[BaseAlgorithm], str, bool, dict[str, Any]]] = {
    "ppo-discrete": (PPO, SPREAD, False, ON_POLICY),
    "ppo-box": (PPO, SPREAD, True, ON_POLICY),
    "a2c-box": (A2C, DEFENSE, False, {"n_steps": 8}),
    "dqn": (DQN, SPREAD, False, OFF_POLICY),
    "td3": (TD3, DEFENSE, False, OFF_POLICY),
    "sac": (SAC, DEFENSE, False, OFF_POLICY),
}


@pytest.mark.parametrize("case", list(CASES))
def test_onnx_actions_equal_predict(tmp_path: Path, case: str) -> None:
    algo, env_id, continuous, kwargs = CASES[case]
    env = make_env(env_id, continuous)
    model = algo("MlpPolicy", env, **small(), **kwargs)
    model.learn(128)
    zip_path = save_model(model, tmp_path / case)
    out = export_onnx(zip_path, tmp_path / "actor.onnx")
    assert out == tmp_path / "actor.onnx" and out.is_file()
    assert_same_actions(model, out, env)

    assert metadata_path(out).name == "actor.onnx.json"
    meta = json.loads(metadata_path(out).read_text())
    assert meta["algo"] == algo.__name__.lower() and meta["env_id"] == env_id and meta["n_agents"] == 2
    assert meta["env_kwargs"] == env_kwargs(env_id, continuous) and meta["source"] == str(zip_path)
    obs_shape = list(env.observation_space.shape or ())
    assert meta["input"] == {"name": "obs", "dtype": "float32", "shape": ["batch", *obs_shape]}
    assert meta["output"]["dtype"] == ("int64" if case in ("ppo-discrete", "dqn") else "float32")
    assert meta["action_space"]["type"] == type(env.action_space).__name__
    assert meta["observation_space"]["low"][0] == "-inf"  # strict JSON


def test_actor_predict_actions_protocol(tmp_path: Path) -> None:
    """A policy whose ``actor`` has ``predict_actions`` is exported through it (then unscaled, as predict does)."""
    env = make_env(DEFENSE)
    model = TD3("MlpPolicy", env, **small(), **OFF_POLICY)
    actor = model.policy.actor
    actor.predict_actions = actor.forward  # type: ignore[assignment]
    out = export_onnx(model, tmp_path / "actor.onnx")
    assert json.loads(metadata_path(out).read_text())["actor"] == "TD3Policy.actor.predict_actions()"
    assert_same_actions(model, out, env, n_steps=2)


@pytest.mark.parametrize("deterministic_action", ["softmax", "argmax"])
def test_maddpg_onnx_actor_protocol(tmp_path: Path, deterministic_action: str) -> None:
    maddpg = pytest.importorskip("sb3_marl.maddpg")
    env = make_env(DEFENSE)
    kwargs = small()
    kwargs["policy_kwargs"]["deterministic_action"] = deterministic_action
    model = maddpg.MADDPG("MlpPolicy", env, **kwargs, **OFF_POLICY)
    model.learn(64)
    out = export_onnx(model, tmp_path / "actor.onnx")
    assert json.loads(metadata_path(out).read_text())["actor"] == "MADDPGPolicy.onnx_actor()"
    assert_same_actions(model, out, env, n_steps=2)
    actions, _ = model.predict(env.reset(), deterministic=True)
    one_hot = np.isin(actions, (0.0, 1.0)).all() and np.allclose(actions.sum(axis=-1), 1.0)
    assert one_hot == (deterministic_action == "argmax")  # softmax actions are interior points of the simplex


@pytest.mark.parametrize("algo", [RecurrentPPO, MaskablePPO])
def test_unsupported_class_is_named(tmp_path: Path, algo: type[BaseAlgorithm]) -> None:
    policy = "MlpLstmPolicy" if algo is RecurrentPPO else "MlpPolicy"
    model = algo(policy, make_env(SPREAD), **small(), **ON_POLICY)
    with pytest.raises(ExportError, match=rf"{algo.__name__} \(\w+Policy\) is not supported.*Supported: PPO and A2C"):
        export_onnx(model, tmp_path / "actor.onnx")
    assert not (tmp_path / "actor.onnx").exists()


def test_cli_exports_and_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = PPO("MlpPolicy", make_env(DEFENSE), **small(), **ON_POLICY)
    zip_path = save_model(model, tmp_path / "ppo")
    out = tmp_path / "out.onnx"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    args = [sys.executable, "-m", "sb3_marl.export", str(zip_path), "--onnx", str(out)]
    proc = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert out.is_file() and metadata_path(out).is_file()
    assert str(out) in proc.stdout and "max |onnx - predict|" in proc.stdout and "256 random observations" in proc.stdout

    with pytest.raises(SystemExit) as exit_info:
        main([str(tmp_path / "missing.zip"), "--onnx", str(out)])
    assert exit_info.value.code == 2 and "no saved model" in capsys.readouterr().err
