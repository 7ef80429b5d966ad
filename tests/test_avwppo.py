"""AVWPPO: the switches, the wind-guided term, the value used for GAE, save / load, determinism, the osl runner."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure

from sb3_marl import AVWPPO, load, make_vec_env, save_model
from sb3_marl.avwppo import MissingWindInfoError, combine_values, wind_bonus
from sb3_marl.registry import ALGOS

ENV_ID = "OdorSource-Low-v0"
SMALL: dict[str, Any] = {"n_steps": 16, "batch_size": 32, "n_epochs": 2, "policy_kwargs": {"net_arch": [32, 32]}}


def make_env(n: int = 2, seed: int = 0) -> Any:
    return make_vec_env(ENV_ID, n_envs=n, seed=seed)


def params(model: Any) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def test_registered_and_exported() -> None:
    import sb3_marl

    assert ALGOS["avwppo"] is AVWPPO is sb3_marl.AVWPPO


def test_switches_off_is_ppo_bit_for_bit() -> None:
    """aux_value='none', w_wind=0: the same parameters as SB3's PPO after the same seeded learning."""
    ppo = PPO("MlpPolicy", make_env(), seed=3, **SMALL).learn(64)
    avw = AVWPPO("MlpPolicy", make_env(), aux_value="none", w_wind=0.0, seed=3, **SMALL).learn(64)
    a, b = params(ppo), params(avw)
    assert len(a) == len(b)
    assert all(th.equal(x, y) for x, y in zip(a, b, strict=True))
    # and the auxiliary head exists (and changes the parameters) when switched on
    on = AVWPPO("MlpPolicy", make_env(), aux_value="mean", w_wind=0.0, seed=3, **SMALL)
    assert on.policy.aux_value_net is not None and len(params(on)) == len(a) + 6


def test_wind_bonus_formula() -> None:
    """w_wind * h * cos(heading - upwind), upwind = direction of -wind; 0 without detection."""
    infos = [
        {"wind": [0.5, 0.0], "detected": True, "heading": math.pi},  # straight upwind
        {"wind": [0.5, 0.0], "detected": True, "heading": 0.0},  # downwind
        {"wind": [0.3, 0.4], "detected": True, "heading": math.pi / 4},
        {"wind": [0.5, 0.0], "detected": False, "heading": math.pi},  # outside the plume
        {"wind": [0.5, 0.0], "detected": True, "heading": math.pi / 2},  # crosswind
    ]
    expected = [0.2, -0.2, 0.2 * math.cos(math.pi / 4 - math.atan2(-0.4, -0.3)), 0.0, 0.0]
    np.testing.assert_allclose(wind_bonus(infos, 0.2), expected, atol=1e-7)
    # the heading falls back on the action taken (k * 45 degrees)
    fallback = wind_bonus([{"wind": [0.5, 0.0], "detected": True}], 0.2, actions=np.array([4]))
    np.testing.assert_allclose(fallback, [0.2], atol=1e-7)
    with pytest.raises(MissingWindInfoError, match="w_wind=0"):
        wind_bonus([{"detected": True}], 0.2)
    assert wind_bonus([{}], 0.0).tolist() == [0.0]  # w_wind=0 reads nothing


@pytest.mark.parametrize("aux_value", ["mean", "min"])
def test_gae_value_is_the_combination_of_the_heads(aux_value: str) -> None:
    model = AVWPPO("MlpPolicy", make_env(), aux_value=aux_value, seed=0, **SMALL)  # type: ignore[arg-type]
    _, callback = model._setup_learn(64, None)
    assert model.env is not None
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    buffer = model.rollout_buffer
    obs = th.as_tensor(buffer.observations.reshape(-1, buffer.observations.shape[-1]))
    with th.no_grad():
        v1, v2 = model.policy.value_heads(obs)
    assert v2 is not None and not th.allclose(v1, v2)  # two different heads
    expected = 0.5 * (v1 + v2) if aux_value == "mean" else th.minimum(v1, v2)
    np.testing.assert_allclose(buffer.values.reshape(-1), expected.numpy().reshape(-1), rtol=1e-5, atol=1e-6)
    assert th.all(th.minimum(v1, v2) <= combine_values(v1, v2, "mean") + 1e-7)
    with th.no_grad():
        np.testing.assert_allclose(model.policy.predict_values(obs).numpy(), expected.numpy(), rtol=1e-5, atol=1e-6)


def test_learn_logs_aux_loss_and_wind_bonus(tmp_path: Path) -> None:
    model = AVWPPO("MlpPolicy", make_env(), seed=0, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(96)
    log = pd.read_csv(tmp_path / "progress.csv")
    assert log["train/aux_value_loss"].notna().any()
    assert log["rollout/wind_bonus"].notna().all()
    assert (log["rollout/wind_bonus"].abs() <= 0.2 + 1e-6).all()


def test_save_load_same_predictions_and_seeded_determinism(tmp_path: Path) -> None:
    env = make_env()
    model = AVWPPO("MlpPolicy", env, aux_value="min", w_wind=0.3, seed=1, **SMALL).learn(64)
    save_model(model, tmp_path / "model", env)
    loaded = load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded, AVWPPO) and loaded.aux_value == "min" and loaded.w_wind == 0.3
    obs = env.reset()
    for a, b in zip(params(model), params(loaded), strict=True):
        assert th.equal(a, b)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    obs_t = th.as_tensor(obs)
    with th.no_grad():
        assert th.equal(model.policy.predict_values(obs_t), loaded.policy.predict_values(obs_t))
    again = AVWPPO("MlpPolicy", make_env(), aux_value="min", w_wind=0.3, seed=1, **SMALL).learn(64)
    assert all(th.equal(a, b) for a, b in zip(params(model), params(again), strict=True))


def test_bad_switches() -> None:
    with pytest.raises(ValueError, match="aux_value"):
        AVWPPO("MlpPolicy", make_env(1), aux_value="max")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="w_wind"):
        AVWPPO("MlpPolicy", make_env(1), w_wind=float("nan"))


@pytest.mark.slow  # two training subprocesses and their evaluations: about 2 minutes on 2 busy cores
def test_osl_runner_end_to_end(tmp_path: Path) -> None:
    """The osl command on a tiny budget: runs, heuristic cells, tables, curves; a second call skips everything."""
    cmd = [
        sys.executable,
        "-m",
        "sb3_marl.experiments",
        "osl",
        "--seeds",
        "1",
        "--algos",
        "ppo",
        "avwppo",
        "random",
        "--conditions",
        "low",
        "--timesteps",
        "2048",
        "--eval-episodes",
        "4",
        "--results",
        str(tmp_path),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    for name in ("ppo_low_s0", "avwppo_low_s0"):
        result = json.loads((tmp_path / "osl" / "runs" / name / "result.json").read_text())
        assert result["final_eval"]["episodes"] == 4
        assert result["timesteps"] >= 2048
    ppo = json.loads((tmp_path / "osl" / "runs" / "ppo_low_s0" / "result.json").read_text())
    assert ppo["hyperparams"]["aux_value"] == "none" and ppo["env_kwargs"]["wind_obs"] is False
    table = (tmp_path / "osl.md").read_text()
    assert "| PPO | 1 |" in table and "| AVW-PPO | 1 |" in table and "| random walk |" in table
    assert (tmp_path / "osl_curves.png").is_file()
    assert not (tmp_path / "osl_obstacles.md").exists()  # no obstacle condition requested
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert again.returncode == 0 and "2 finished before (skipped), 0 to run" in again.stdout


def test_odor_source_example(tmp_path: Path) -> None:
    """examples/odor_source_avwppo.py with a tiny budget: a zip, both summaries, a GIF of one episode (a subprocess
    with a timeout, so that an env that never ends an episode fails the test instead of hanging the suite)."""
    example = Path(__file__).resolve().parents[1] / "examples" / "odor_source_avwppo.py"
    cmd = [sys.executable, str(example), "--timesteps", "2048", "--episodes", "4", "--gif-frames", "10"]
    cmd += ["--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = {line.split(":")[0].strip(): line for line in out.stdout.splitlines() if "SR " in line}
    assert "(4 episodes)" in lines["AVW-PPO"] and "(4 episodes)" in lines["surge-cast"]
    for phase in ("training AVW-PPO on OdorSource-Low-v0 for 2048 steps", "evaluating AVW-PPO and surge-cast", "drawing"):
        assert phase in out.stdout, phase  # a line as each step starts
    zip_path = tmp_path / "avwppo_OdorSource-Low-v0.zip"
    assert zip_path.is_file() and (tmp_path / "avwppo_OdorSource-Low-v0.gif").stat().st_size > 0
    assert isinstance(load(zip_path, device="cpu"), AVWPPO)
