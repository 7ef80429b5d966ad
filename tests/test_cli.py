"""train.py / enjoy.py / python -m sb3_marl.evaluate as a user runs them (subprocesses)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3.common.monitor import load_results
from stable_baselines3.common.results_plotter import X_TIMESTEPS, ts2xy

from sb3_marl.saving import load, read_metadata

ROOT = Path(__file__).resolve().parents[1]
SPREAD = "mpe2/simple_spread_v3"
SMALL = ["-params", "n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:2", "--env-kwargs", "N:2", "max_cycles:10"]


def run(*args: str, check: bool = True, extra_path: tuple[Path, ...] = ()) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *(str(p) for p in extra_path), env.get("PYTHONPATH", "")])
    env["OMP_NUM_THREADS"] = "1"
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{args} exited {proc.returncode}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
        )
    return proc


def run_dir(folder: Path, algo: str = "ppo", name: str = "mpe2-simple_spread_v3", run_id: int = 1) -> Path:
    return folder / algo / f"{name}_{run_id}"


def train_seed_1(folder: Path) -> None:
    run(
        "train.py",
        "--algo",
        "ppo",
        "--env",
        SPREAD,
        "-n",
        "256",
        "--seed",
        "1",
        "-f",
        str(folder),
        "--eval-freq",
        "128",
        *SMALL,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("logs")
    train_seed_1(folder)
    return folder


def test_monitor_file_counts_agent_steps_for_plot_train(trained: Path) -> None:
    """``rl_zoo3.plots.plot_train``'s x axis, ``ts2xy(load_results(run), "timesteps")`` (the running sum of the monitor's
    ``l``), is in agent-steps, the unit of ``-n``: by step 64 each of the 2 copies of 2 agents ended 6 episodes of 10."""
    frame = load_results(str(run_dir(trained)))
    x, _ = ts2xy(frame, X_TIMESTEPS)
    assert len(frame) == 12 and (frame["steps"] == 10).all() and (frame["l"] == 2 * 10).all()
    assert x[-1] == 2 * 6 * 20 and 256 - 2 * 2 * 10 < x[-1] <= 256


def test_train_writes_rl_zoo_layout(trained: Path) -> None:
    out = run_dir(trained)
    for name in ("mpe2-simple_spread_v3.zip", "best_model.zip", "evaluations.npz", "monitor.csv"):
        assert (out / name).is_file(), name
    params = out / "mpe2-simple_spread_v3"
    config = yaml.safe_load((params / "config.yml").read_text())
    args = yaml.safe_load((params / "args.yml").read_text())
    assert config["n_steps"] == 32 and config["policy_kwargs"]["activation_fn"] == "nn.Tanh"
    assert config["env_kwargs"] == {"N": 2, "max_cycles": 10}
    assert args["seed"] == 1 and args["env"] == SPREAD
    assert "train.py" in (params / "command.txt").read_text()
    metadata = read_metadata(out / "mpe2-simple_spread_v3.zip")
    assert metadata is not None and metadata["env_kwargs"] == {"N": 2, "max_cycles": 10} and metadata["n_agents"] == 2
    evaluations = np.load(out / "evaluations.npz")
    assert evaluations["results"].shape[1] == 5  # --eval-episodes 5, counted per copy episode


def test_same_seed_gives_identical_zips(trained: Path, tmp_path: Path) -> None:
    train_seed_1(tmp_path)
    first = load(run_dir(trained) / "mpe2-simple_spread_v3.zip", device="cpu")
    second = load(run_dir(tmp_path) / "mpe2-simple_spread_v3.zip", device="cpu")
    for a, b in zip(first.policy.state_dict().values(), second.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)


def test_enjoy_prints_return_length_and_writes_gif(trained: Path, tmp_path: Path) -> None:
    gif = tmp_path / "run.gif"
    proc = run("enjoy.py", "--algo", "ppo", "--env", SPREAD, "-f", str(trained), "-n", "30", "--gif", str(gif))
    assert "Episodes: 3" in proc.stdout  # -n counts timesteps (rl-zoo3): 30 steps are 3 episodes of max_cycles 10
    assert "Mean return (per agent):" in proc.stdout and "Mean length: 10.0" in proc.stdout
    assert gif.stat().st_size > 1000


def test_evaluate_json_last_line(trained: Path) -> None:
    proc = run("-m", "sb3_marl.evaluate", "--env", SPREAD, "--algo", "ppo", "-f", str(trained), "-n", "4", "--json")
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 4 and summary["mean_length"] == 10.0
    random = run("-m", "sb3_marl.evaluate", "--env", SPREAD, "--policy", "random", "-n", "6", "--json")
    assert json.loads(random.stdout.strip().splitlines()[-1])["episodes"] == 6


def test_enjoy_into_other_agent_count_names_the_scenarios(trained: Path) -> None:
    proc = run("enjoy.py", "--algo", "ppo", "--env", SPREAD, "-f", str(trained), "--env-kwargs", "N:3", check=False)
    assert proc.returncode == 2
    assert "model trained on mpe2/simple_spread_v3 with env_kwargs {'N': 2, 'max_cycles': 10} (2 agents" in proc.stderr
    assert "(3 agents, obs shape (18,)" in proc.stderr


def test_fine_tune_from_zip(trained: Path, tmp_path: Path) -> None:
    zip_path = run_dir(trained) / "mpe2-simple_spread_v3.zip"
    run("train.py", "--algo", "ppo", "--env", SPREAD, "-n", "128", "-i", str(zip_path), "-f", str(tmp_path), *SMALL)
    assert (run_dir(tmp_path) / "mpe2-simple_spread_v3.zip").is_file()


@pytest.mark.parametrize(
    ("args", "expected", "listing"),
    [
        (["--algo", "ppp", "--env", SPREAD], "unknown algo 'ppp'. Did you mean 'ppo'?", "Valid algos: a2c, ars"),
        (
            ["--algo", "ppo", "--env", "mpe2/simple_sprad_v3"],
            "Did you mean 'mpe2/simple_spread-v3'",
            "Registered parallel envs",
        ),
    ],
)
def test_unknown_algo_or_env_exit_2(args: list[str], expected: str, listing: str) -> None:
    proc = run("train.py", *args, check=False)
    assert proc.returncode == 2
    assert expected in proc.stderr and listing in proc.stderr


def test_unknown_hyperparameter_is_a_config_error(tmp_path: Path) -> None:
    proc = run(
        "train.py", "--algo", "ppo", "--env", SPREAD, "-n", "64", "-f", str(tmp_path), "-params", "n_stepz:5", check=False
    )
    assert proc.returncode == 2
    assert "-params: unknown hyperparameter 'n_stepz' for ppo; did you mean 'n_steps'?" in proc.stderr
    assert "zoo_configs/ppo.yml" not in proc.stderr  # the mistake is -params', not the file's


def test_env_packages_registers_a_third_party_env(tmp_path: Path) -> None:
    extra = (ROOT / "tests" / "dummy_env_pkg", ROOT / "tests")
    args = ["--algo", "ppo", "--env", "dummy/toy-v0", "--env-packages", "dummy_marl_envs", "-f", str(tmp_path)]
    run("train.py", *args, "-n", "256", "-params", "n_steps:32", "batch_size:32", "n_epochs:1", extra_path=extra)
    proc = run("enjoy.py", *args[:4], "--env-packages", "dummy_marl_envs", "-f", str(tmp_path), "-n", "16", extra_path=extra)
    assert "Mean length: 8.0" in proc.stdout


def test_check_nan_stops_with_copy_agent_and_step(tmp_path: Path) -> None:
    extra = (ROOT / "tests" / "dummy_env_pkg", ROOT / "tests")
    proc = run(
        "train.py", "--algo", "ppo", "--env", "dummy/toy-v0", "--env-packages", "dummy_marl_envs", "-f", str(tmp_path),
        "-n", "256", "--check-nan", "--env-kwargs", "nan_at:3", "-params", "n_steps:32", "batch_size:32",
        check=False, extra_path=extra,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "stopped by --check-nan: NaN in rewards of copy 0 / agent 'agent_1' (slot 1) at step 3" in proc.stderr


def test_progress_bar_and_tensorboard(tmp_path: Path) -> None:
    tb = tmp_path / "tb"
    proc = run(
        "train.py", "--algo", "a2c", "--env", SPREAD, "-n", "256", "-f", str(tmp_path), "-P", "-tb", str(tb),
        "-params", "n_envs:2", "n_steps:8", "--env-kwargs", "N:2", "max_cycles:10",
    )  # fmt: skip
    assert "256/256" in proc.stdout + proc.stderr  # SB3's progress bar reached the end
    assert list(tb.rglob("events.out.tfevents.*")), "no tensorboard event file"


def test_enjoy_a_checkpoint_rebuilds_the_trained_scenario(tmp_path: Path) -> None:
    run("train.py", "--algo", "ppo", "--env", SPREAD, "-n", "256", "-f", str(tmp_path), "--save-freq", "128", *SMALL)
    checkpoints = sorted(run_dir(tmp_path).glob("checkpoints/step_*/model.zip"), key=lambda p: int(p.parent.name[5:]))
    assert checkpoints, "no checkpoint written"
    steps = checkpoints[-1].parent.name.split("_")[1]
    proc = run("enjoy.py", "--algo", "ppo", "--env", SPREAD, "-f", str(tmp_path), "--load-checkpoint", steps, "-n", "20")
    assert "Mean length: 10.0" in proc.stdout  # max_cycles 10 and N=2 come from the run's config.yml


@pytest.fixture(scope="module")
def normalized(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny run trained with ``normalize: true`` (its statistics in ``<run>/<env>/vecnormalize.json``)."""
    folder = tmp_path_factory.mktemp("normalized")
    params = [*SMALL[: SMALL.index("--env-kwargs")], "normalize:true", *SMALL[SMALL.index("--env-kwargs") :]]
    run("train.py", "--algo", "ppo", "--env", SPREAD, "-n", "256", "--seed", "1", "-f", str(folder), *params)
    assert (run_dir(folder) / "mpe2-simple_spread_v3" / "vecnormalize.json").is_file()
    return folder


def spy_on_env(monkeypatch: pytest.MonkeyPatch, module: Any, name: str = "evaluate_episodes") -> list[Any]:
    """:return: the envs ``module``'s ``name`` function is given (recorded, then the real one runs)"""
    seen: list[Any] = []
    real = getattr(module, name)

    def spy(policy: Any, env: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(env)
        return real(policy, env, *args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    return seen


def assert_frozen_statistics(env: Any, stats_file: Path) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    saved = json.loads(stats_file.read_text())
    assert isinstance(env, VecNormalize) and not env.training and not env.norm_reward
    obs_rms: Any = env.obs_rms
    np.testing.assert_array_equal(obs_rms.mean, saved["obs_rms"]["mean"])
    np.testing.assert_array_equal(obs_rms.var, saved["obs_rms"]["var"])


def test_evaluate_and_enjoy_use_the_runs_vecnormalize_statistics(
    normalized: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A normalized run is scored on observations normalized with its saved statistics, frozen."""
    import sb3_marl.cli.enjoy as enjoy_cli
    import sb3_marl.cli.evaluate as evaluate_cli

    stats = run_dir(normalized) / "mpe2-simple_spread_v3" / "vecnormalize.json"
    seen = spy_on_env(monkeypatch, evaluate_cli)
    summary = evaluate_cli.evaluate(SPREAD, folder=str(normalized), algo="ppo", n_episodes=4)
    assert summary["episodes"] == 4 and summary["mean_length"] == 10.0
    assert_frozen_statistics(seen[-1], stats)
    seen = spy_on_env(monkeypatch, enjoy_cli, "play")  # enjoy steps -n timesteps (rl-zoo3), not episodes
    enjoy_cli.main(["--algo", "ppo", "--env", SPREAD, "-f", str(normalized), "-n", "20"])
    assert "Episodes: 2" in capsys.readouterr().out
    assert_frozen_statistics(seen[-1], stats)
