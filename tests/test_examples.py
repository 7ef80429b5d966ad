"""The example stories (``examples/*.py``) run and do what they say, with small budgets."""

from __future__ import annotations

import ast
import importlib.util
import math
import os
import re
import resource
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from sb3_marl import make_vec_env
from sb3_marl.saving import load, read_metadata

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
ENV_ID = "mpe2/simple_spread_v3"


def load_example(name: str) -> ModuleType:
    """Import ``examples/<name>.py`` by path (examples/ is not a package)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Story 1 with a tiny budget (two PPO rollouts), shared by the tests of stories 2 and 3."""
    out = tmp_path_factory.mktemp("train")
    return load_example("train_ppo_spread").main(["--timesteps", "3072", "--eval-episodes", "4", "--out", str(out)])


def test_train_saves_a_loadable_model(trained: dict[str, Any]) -> None:
    path = Path(trained["model_path"])
    assert path.is_file() and path.suffix == ".zip"
    assert trained["timesteps"] >= 3072
    for key in ("random_mean_return", "random_std_return", "trained_mean_return", "trained_std_return", "improvement"):
        assert math.isfinite(trained[key]), key
    metadata = read_metadata(path)
    assert metadata is not None
    assert metadata["env_id"] == ENV_ID
    assert metadata["env_kwargs"] == {"N": 3, "max_cycles": 25}
    assert metadata["n_agents"] == 3 and metadata["algo"] == "ppo"
    venv = make_vec_env(ENV_ID, n_envs=2, env_kwargs=metadata["env_kwargs"])
    try:
        model = load(path, env=venv, device="cpu")
        actions, _ = model.predict(venv.reset(), deterministic=True)
        assert actions.shape == (venv.num_envs,)
        assert model.num_timesteps == trained["timesteps"]
    finally:
        venv.close()


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.py")), ids=lambda path: path.stem)
def test_docstring_states_a_measured_time(path: Path) -> None:
    """Every example says how long its default budget takes on a 2-core machine (and whether it was loaded)."""
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert re.search(r"^Time\b.*?\d+(\.\d+)? (s|min)\b.*?2 cores", doc, re.MULTILINE | re.DOTALL), doc[-400:]


def test_load_and_act_per_agent_equals_batched(trained: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    result = load_example("load_and_act").main(["--model", trained["model_path"], "--show-steps", "2"])
    assert "playing one episode, each agent deciding from its own observation" in capsys.readouterr().out
    assert result["per_agent_matches_batched"] is True
    assert result["agents"] == ["agent_0", "agent_1", "agent_2"]
    assert result["episode_length"] == 25 == len(result["own_actions"])
    own, batched = np.array(result["own_actions"]), np.array(result["batched_actions"])
    assert own.shape == (25, 3)
    np.testing.assert_array_equal(own, batched)
    assert ((own >= 0) & (own < 5)).all()
    # The VecEnv's episode return is the mean over agents of the returns the script summed agent by agent.
    assert math.isfinite(result["episode_return"])
    assert result["episode_return"] == pytest.approx(np.mean(result["agent_returns"]), abs=1e-4)


def test_load_and_act_trains_a_tiny_model_without_model_flag(tmp_path: Path) -> None:
    result = load_example("load_and_act").main(["--train-timesteps", "1536", "--out", str(tmp_path)])
    assert Path(result["model_path"]).parent == tmp_path
    assert Path(result["model_path"]).is_file()
    assert result["per_agent_matches_batched"] is True
    assert math.isfinite(result["episode_return"])


def test_evaluate_policy_counts_episodes_and_is_reproducible(
    trained: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    example = load_example("evaluate_policy")
    argv = ["--model", trained["model_path"], "--episodes", "6", "--n-envs", "4", "--seed", "3"]
    first = example.main(argv)
    assert "evaluating the trained and a random policy on 6 episodes each" in capsys.readouterr().out
    for name in ("trained", "random"):
        assert first[name]["episodes"] == 6
        assert first[name]["mean_length"] == 25.0
        assert math.isfinite(first[name]["mean_return"]) and math.isfinite(first[name]["std_return"])
    assert len(first["trained_returns"]) == len(first["random_returns"]) == 6
    assert 0.0 <= first["p_value"] <= 1.0
    assert math.isfinite(first["t_statistic"])
    # Fixed seeds: the same call gives the same episodes, for the deterministic policy and the random baseline.
    second = example.main(argv)
    assert second["trained_returns"] == first["trained_returns"]
    assert second["random_returns"] == first["random_returns"]
    assert second["p_value"] == first["p_value"]


def test_evaluate_policy_trains_a_model_without_model_flag(tmp_path: Path) -> None:
    result = load_example("evaluate_policy").main(["--train-timesteps", "1536", "--episodes", "5", "--out", str(tmp_path)])
    assert Path(result["model_path"]).is_file()
    assert result["trained"]["episodes"] == result["random"]["episodes"] == 5


def test_train_script_default_budget_runs_in_time(tmp_path: Path) -> None:
    """The default budget of the script itself, as a user runs it (the script sets its own torch thread count). Its
    CPU time, not the wall time that other processes on the machine stretch, stays within twice the docstring's 39 s
    on an idle 2-core machine (one thread: wall time there is CPU time)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    env.pop("OMP_NUM_THREADS", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "train_ppo_spread.py"), "--out", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    assert cpu < 90, f"{cpu:.0f} s of CPU time"
    assert "before (random policy)" in proc.stdout and "after  (PPO, shared)" in proc.stdout
    assert "training PPO for 60000 agent-steps" in proc.stdout  # a line as each step starts
    assert (tmp_path / "ppo_simple_spread.zip").is_file()
