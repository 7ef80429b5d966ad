"""
The trained policies shipped in ``trained_agents/`` (installed as ``sb3_marl.trained_agents``).

Every shipped policy is found (a policy added later is tested without a change here; a team pair, ``teams``, as
the rest: each of its zips), loads through the safe loader,
and scored on 100 episodes of its ``evaluation.json``'s seed it reproduces the recorded 1000-episode figures within
a tolerance:

- a rate ``p`` (MHR, MSR, the odor env's SR, the warehouse's arrival rate: per-episode values in [0, 1]):
  ``|p100 - p1000| <= 4 * sqrt(p(1-p)/100) + 0.01``. A per-episode value in [0, 1] with mean ``p`` has variance at
  most ``p(1-p)`` (equality for a 0/1
  outcome), so ``sqrt(p(1-p)/100)`` bounds the standard error of a 100-episode mean; 4 of them make a false failure
  rarer than 1 in 10,000 even though the episodes are not independent of the 1000 (they are the first 2 of each of the
  50 env copies, the same seeds); the 0.01 covers a rate near 0 or 1, where ``p(1-p)`` vanishes, and float
  differences between platforms.
- the mean return: ``|r100 - r1000| <= 4 * std_return / sqrt(100) + 0.01 * |r1000|`` with the recorded standard
  deviation of the episode returns (the same reasoning).
"""

from __future__ import annotations

import json
import math
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hostile import REPO, assert_refused, run_entry

import sb3_marl.pretrained as pretrained
from sb3_marl.cli.enjoy import main as enjoy_main
from sb3_marl.evaluate import evaluate
from sb3_marl.registry import TEAMS_ALGO
from sb3_marl.saving import load, read_metadata

SHIPPED = pretrained.list_pretrained()
IDS = [f"{algo}-{env}" for algo, env in SHIPPED]
#: The metrics checked as rates, whichever of them an env reports (the warehouse's: the share of AGVs on target at T).
RATES = ("MHR", "MSR", "SR", "success_rate", "arrival_rate")
EPISODES = 100


def rate_tolerance(p: float, n: int = EPISODES) -> float:
    """:return: the allowed gap of an ``n``-episode rate from the recorded ``p`` (see the module docstring)"""
    return 4 * math.sqrt(p * (1 - p) / n) + 0.01


def test_shipped_policies_are_found() -> None:
    assert ("maddpg", "DefenseAttack-5v3-v0") in SHIPPED
    root = pretrained.root()
    assert root.is_dir() and (root / "maddpg" / "DefenseAttack-5v3-v0_1" / "DefenseAttack-5v3-v0.zip").is_file()


@pytest.mark.parametrize(("algo", "env_id"), SHIPPED, ids=IDS)
def test_each_has_its_run_files(algo: str, env_id: str) -> None:
    """rl-zoo's layout: the zip (a team pair: one per team), ``<env>/config.yml``, ``args.yml`` and ``command.txt``,
    and the evaluation JSON."""
    run = pretrained.pretrained_run(algo, env_id)
    assert (run.model is None) == (algo == TEAMS_ALGO) and run.zips
    if algo == TEAMS_ALGO:
        assert {"attacker", "defender"} <= set(run.teams)
    params = run.params
    for name in ("config.yml", "args.yml", "command.txt"):
        assert (params / name).is_file(), params / name
    assert "train.py" in (params / "command.txt").read_text()
    evaluation = pretrained.pretrained_evaluation(algo, env_id)
    command = shlex.split(evaluation["command"])
    assert command[:3] == ["python", "-m", "sb3_marl.evaluate"] and "--json" in command
    result = evaluation["result"]
    assert result["env"] == env_id and result["episodes"] == int(command[command.index("-n") + 1])
    assert result["seed"] == int(command[command.index("--seed") + 1])
    assert all(path.stat().st_size < 5 * 2**20 for path in run.zips)  # a few MB in all


@pytest.mark.parametrize(("algo", "env_id"), SHIPPED, ids=IDS)
def test_each_loads_through_the_safe_loader(algo: str, env_id: str) -> None:
    run = pretrained.pretrained_run(algo, env_id)
    if run.model is not None:
        model = load(run.model, device="cpu", algo=algo)  # unsafe=False: no pickle
        assert type(model).__name__.lower() == algo
    for team, path in run.teams.items():  # a team pair: each zip plays its own team
        metadata = read_metadata(path)
        assert metadata is not None and metadata["team"] == team and metadata["env_id"] == env_id
        model = load(path, device="cpu")
        assert type(model).__name__.lower() == metadata["algo"]


@pytest.mark.parametrize(("algo", "env_id"), SHIPPED, ids=IDS)
def test_each_reproduces_its_recorded_metrics(algo: str, env_id: str) -> None:
    recorded: dict[str, Any] = pretrained.pretrained_evaluation(algo, env_id)["result"]
    summary = evaluate(env_id, "pretrained", algo=algo, n_episodes=EPISODES, seed=recorded["seed"])
    assert summary["episodes"] == EPISODES
    rates = [key for key in RATES if isinstance(recorded.get(key), float | int)]
    assert rates, f"evaluation.json of {algo} on {env_id} records none of {RATES}"
    gaps = {key: (summary[key], recorded[key], rate_tolerance(recorded[key])) for key in rates}
    mean, std = recorded["mean_return"], recorded["std_return"]
    gaps["mean_return"] = (summary["mean_return"], mean, 4 * std / math.sqrt(EPISODES) + 0.01 * abs(mean))
    far = {key: gap for key, gap in gaps.items() if abs(gap[0] - gap[1]) > gap[2]}
    assert not far, f"(100 episodes, 1000 recorded, tolerance): {far}"


@pytest.mark.parametrize(("algo", "env_id"), SHIPPED, ids=IDS)
def test_enjoy_pretrained_in_a_child_process(algo: str, env_id: str, tmp_path: Path) -> None:
    """``enjoy.py --pretrained -n 200 --no-render`` from an empty folder: exit 0, the episodes and their metrics."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    args = [
        sys.executable,
        str(REPO / "enjoy.py"),
        "--algo",
        algo,
        "--env",
        env_id,
        "--pretrained",
        "-n",
        "200",
        "--no-render",
    ]
    proc = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = dict(line.split(": ", 1) for line in proc.stdout.splitlines() if ": " in line)
    # a team pair is reported as a pairing: MAR (the game's mean return) and each team's
    mean = "MAR" if algo == TEAMS_ALGO else "Mean return (per agent)"
    assert int(lines["Episodes"]) >= 1 and mean in lines
    recorded = pretrained.pretrained_evaluation(algo, env_id)["result"]
    assert {key for key in RATES if key in recorded} <= set(lines), proc.stdout


def test_enjoy_pretrained_writes_a_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gif = tmp_path / "out.gif"
    enjoy_main(["--algo", "maddpg", "--env", "DefenseAttack-5v3-v0", "--pretrained", "-n", "40", "--gif", str(gif)])
    assert "Episodes: 1\n" in capsys.readouterr().out and gif.stat().st_size > 1000


def test_evaluate_json_of_a_pretrained_policy(tmp_path: Path) -> None:
    """What the README says: one JSON object on stdout, without ``--algo`` when one algorithm is shipped for the env."""
    args = ["-m", "sb3_marl.evaluate", "--env", "DefenseAttack-5v3-v0", "--policy", "pretrained", "-n", "4", "--json"]
    outcome = run_entry(args, tmp_path)
    assert outcome.returncode == 0, outcome.describe()
    summary = json.loads(outcome.stdout)
    assert summary["episodes"] == 4 and summary["policy"].endswith("DefenseAttack-5v3-v0.zip")


@pytest.mark.parametrize(
    "args",
    [
        [str(REPO / "enjoy.py"), "--algo", "ppo", "--env", "DefenseAttack-5v3-v0", "--pretrained"],
        ["-m", "sb3_marl.evaluate", "--env", "Warehouse-None-5-v0", "--policy", "pretrained"],
        [str(REPO / "enjoy.py"), "--algo", "teams", "--env", "DefenseAttackTeams-2v2-v0", "--pretrained"],
        ["-m", "sb3_marl.evaluate", "--env", "DefenseAttackTeams-2v2-v0", "--policy", "pretrained"],
    ],
    ids=["enjoy", "evaluate", "enjoy-teams", "evaluate-teams"],
)
def test_missing_pretrained_policy_lists_the_shipped_ones(args: list[str], tmp_path: Path) -> None:
    env_id, algo = args[args.index("--env") + 1], args[args.index("--algo") + 1] if "--algo" in args else None
    assert not any(env == env_id and algo in (None, shipped) for shipped, env in SHIPPED)  # nothing shipped for it
    line = assert_refused(run_entry(args, tmp_path), tmp_path, must_mention="no trained policy for")
    assert "available: " in line and "maddpg on DefenseAttack-5v3-v0" in line
