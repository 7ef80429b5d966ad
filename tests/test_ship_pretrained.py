"""
``python -m sb3_marl.ship_pretrained``: tiny real runs (a PPO run, a team run) packaged into a temporary
``trained_agents`` root, then found, played and scored as the shipped policies are (the root monkeypatched).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch as th
from hostile import REPO, assert_refused, run_entry
from test_evaluation_seeds import ENV_ID as DEFENSE_ID
from test_evaluation_seeds import tiny_defender_zip

import sb3_marl.pretrained as pretrained
from sb3_marl.cli.enjoy import main as enjoy_main
from sb3_marl.cli.evaluate import main as evaluate_main
from sb3_marl.evaluate import evaluate
from sb3_marl.run_loading import env_for_model
from sb3_marl.saving import load, save_model
from sb3_marl.ship_pretrained import main as ship_main
from sb3_marl.ship_pretrained import ship_run, strip_optimizer_state
from sb3_marl.vec_env import make_vec_env

TEAMS_ID = "DefenseAttackTeams-2v2-v0"
SPREAD = "mpe2/simple_spread_v3"
SPREAD_NAME = "mpe2-simple_spread_v3"
TINY_PPO = ["-params", "n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:2", "--env-kwargs", "N:2", "max_cycles:10"]
TINY_TEAMS = [
    "-params",
    "n_envs:2",
    *(f"{team}.{key}" for team in ("attacker", "defender") for key in ("learning_starts:64", "batch_size:32")),
]
TEAMS_COMMAND = f"python train.py --algo teams --env {TEAMS_ID} -n 2000 --seed 1"


def train(folder: Path, *args: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    argv = [sys.executable, str(REPO / "train.py"), *args, "--seed", "1", "-f", str(folder)]
    proc = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished PPO run and a finished team run (both learn: their optimizers hold Adam's state)."""
    folder = tmp_path_factory.mktemp("logs")
    train(folder, "--algo", "ppo", "--env", SPREAD, "-n", "256", *TINY_PPO)
    train(folder, "--algo", "teams", "--env", TEAMS_ID, "-n", "2000", *TINY_TEAMS)
    return folder


@pytest.fixture
def shipped_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "trained_agents"
    monkeypatch.setattr(pretrained, "root", lambda: root)
    return root


def optimizer_states(path: Path) -> dict[str, int]:
    """:return: optimizer member -> number of parameters it holds state for"""
    with zipfile.ZipFile(path) as archive:
        names = [name for name in archive.namelist() if name.endswith("optimizer.pth")]
        return {name: len(th.load(io.BytesIO(archive.read(name)), weights_only=True)["state"]) for name in names}


def test_ship_a_single_model_run(logs: Path, shipped_root: Path) -> None:
    """The zip without Adam's state (the parameters as trained, ``learn`` still runs), the run's files, the command,
    and an ``evaluation.json`` that the ``--policy pretrained`` evaluation reproduces exactly."""
    run_dir = logs / "ppo" / f"{SPREAD_NAME}_1"
    command = "python train.py --algo ppo --env mpe2/simple_spread_v3 -n 256"
    final = ship_run(run_dir, command, shipped_root, n_episodes=4, seed=3)
    assert final == shipped_root / "ppo" / f"{SPREAD_NAME}_1" and pretrained.list_pretrained() == [("ppo", SPREAD)]
    source, shipped = run_dir / f"{SPREAD_NAME}.zip", final / f"{SPREAD_NAME}.zip"
    assert optimizer_states(source)["policy.optimizer.pth"] > 0 and optimizer_states(shipped) == {"policy.optimizer.pth": 0}
    assert shipped.stat().st_size < source.stat().st_size
    trained, packaged = load(source, device="cpu"), load(shipped, device="cpu")  # the safe loader, exact_match
    for key, value in trained.policy.state_dict().items():
        assert th.equal(value, packaged.policy.state_dict()[key]), key
    assert packaged.policy.optimizer.state_dict()["param_groups"] == trained.policy.optimizer.state_dict()["param_groups"]
    for name in ("config.yml", "args.yml"):
        assert (final / SPREAD_NAME / name).read_bytes() == (run_dir / SPREAD_NAME / name).read_bytes()
    assert (
        final / SPREAD_NAME / "command.txt"
    ).read_text() == "python train.py --algo ppo --env mpe2/simple_spread_v3 -n 256\n"
    evaluation = pretrained.pretrained_evaluation("ppo", SPREAD)
    assert evaluation["command"] == f"python -m sb3_marl.evaluate --env {SPREAD} --policy pretrained -n 4 --seed 3 --json"
    assert evaluation["result"] == evaluate(SPREAD, "pretrained", n_episodes=4, seed=3)
    assert evaluation["result"]["policy"] == str(shipped) and evaluation["training"]["agent_steps"] == trained.num_timesteps
    assert evaluation["training"]["wall_seconds"] >= 0  # from the run's monitor file
    env = env_for_model(shipped, n_envs=2, seed=0)
    model = load(shipped, env=env, device="cpu")
    model.learn(64, reset_num_timesteps=False)  # Adam starts its moments again
    assert len(model.policy.optimizer.state_dict()["state"]) > 0
    env.close()


def test_a_stripped_maddpg_zip_loads_and_learns(tmp_path: Path) -> None:
    """MADDPG's two optimizers (actor, critic) lose their state, keep their groups; the zip loads with ``exact_match``
    and learns on, with the same actor."""
    source = tiny_defender_zip(tmp_path / "trained.zip")
    stripped = tmp_path / "stripped.zip"
    assert strip_optimizer_state(source, stripped) == ["policy.actor_optimizer.pth", "policy.critic_optimizer.pth"]
    assert optimizer_states(stripped) == {"policy.actor_optimizer.pth": 0, "policy.critic_optimizer.pth": 0}
    env = make_vec_env(DEFENSE_ID, n_envs=2, seed=0)
    trained, model = load(source, device="cpu"), load(stripped, env=env, device="cpu")
    obs = env.reset()
    assert (trained.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]).all()
    model.learn(64, reset_num_timesteps=False)  # gradient steps from the first (past learning_starts)
    env.close()
    relearned = optimizer_states(save_model(model, tmp_path / "relearned.zip"))
    assert all(count > 0 for count in relearned.values()), relearned  # Adam's moments again


def test_ship_a_team_run_then_play_and_score_it(
    logs: Path, shipped_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A team run shipped with the command line: listed as ``teams``, played by ``enjoy.py --algo teams --pretrained``
    (and a gif), scored by ``evaluate --policy pretrained --json`` as its ``evaluation.json`` records."""
    run_dir = logs / "teams" / f"{TEAMS_ID}_1"
    ship_main([str(run_dir), "--command", TEAMS_COMMAND, "--root", str(shipped_root), "-n", "6", "--note", "tiny"])
    assert capsys.readouterr().out.startswith(f"Shipped {shipped_root / 'teams' / f'{TEAMS_ID}_1'}: ")
    assert pretrained.list_pretrained() == [("teams", TEAMS_ID)]
    run = pretrained.pretrained_run(None, TEAMS_ID)
    assert run.algo == "teams" and run.model is None and sorted(run.teams) == ["attacker", "defender"]
    for path in run.teams.values():
        assert any(optimizer_states(run_dir / path.name).values()) and not any(optimizer_states(path).values())
        assert load(path, device="cpu").num_timesteps == load(run_dir / path.name, device="cpu").num_timesteps
    evaluation = pretrained.pretrained_evaluation("teams", TEAMS_ID)
    assert evaluation["training"]["note"] == "tiny" and evaluation["result"]["attacker"] == str(run.teams["attacker"])
    assert (run.params / "command.txt").read_text() == TEAMS_COMMAND + "\n"

    gif = tmp_path / "pair.gif"
    enjoy_main(["--algo", "teams", "--env", TEAMS_ID, "--pretrained", "-n", "40", "--no-render", "--gif", str(gif)])
    out = capsys.readouterr().out
    assert f"attackers {run.teams['attacker']} vs defenders {run.teams['defender']}" in out
    assert "Episodes: 1\n" in out and "MHR: " in out and "MSR: " in out and gif.stat().st_size > 1000
    enjoy_main(["--env", TEAMS_ID, "--pretrained", "-n", "40", "--no-render"])  # the only policy of the env
    assert "Episodes: 1\n" in capsys.readouterr().out

    evaluate_main(["--env", TEAMS_ID, "--policy", "pretrained", "-n", "6", "--seed", "12345", "--json"])
    stdout = capsys.readouterr().out
    assert stdout.count("\n") == 1 and json.loads(stdout) == evaluation["result"]  # one JSON object, the recorded one

    with pytest.raises(SystemExit) as exit_info:  # no pair for another scenario: the usual line, listing what there is
        evaluate_main(["--env", "DefenseAttackTeams-5v3-v0", "--algo", "teams", "--policy", "pretrained"])
    assert exit_info.value.code == 2
    assert "no trained policy for teams on DefenseAttackTeams-5v3-v0; available: teams on DefenseAttackTeams-2v2-v0" in (
        capsys.readouterr().err
    )


def test_enjoy_and_evaluate_a_team_run_of_a_log_folder(logs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--algo teams -f LOGS``: the latest team run's attacker and defender zips, as for any other algorithm."""
    enjoy_main(["--algo", "teams", "--env", TEAMS_ID, "-f", str(logs), "-n", "40", "--no-render"])
    assert f"{TEAMS_ID}_1/{TEAMS_ID}_attacker.zip vs defenders" in capsys.readouterr().out
    evaluate_main(["--algo", "teams", "--env", TEAMS_ID, "-f", str(logs), "-n", "2", "--json", "--no-progress"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["defender"].endswith(f"{TEAMS_ID}_1/{TEAMS_ID}_defender.zip") and summary["episodes"] == 2


@pytest.mark.parametrize(
    ("extra", "mention"),
    [
        ([], "exists: pass --force"),
        (["--algo", "ppo"], f"no {TEAMS_ID}.zip"),  # a team run folder taken for a single-model run
        (["--command", " "], "--command is empty"),
    ],
    ids=["shipped-already", "wrong-algo", "empty-command"],
)
def test_ship_refuses_with_one_line(logs: Path, tmp_path: Path, extra: list[str], mention: str) -> None:
    root = tmp_path / "root"
    run_dir = logs / "teams" / f"{TEAMS_ID}_1"
    (root / "teams" / f"{TEAMS_ID}_1").mkdir(parents=True)  # shipped already
    args = ["-m", "sb3_marl.ship_pretrained", str(run_dir), "--command", TEAMS_COMMAND, "--root", str(root), *extra]
    assert_refused(run_entry(args, tmp_path), tmp_path, must_mention=mention)
    assert os.listdir(root / "teams") == [f"{TEAMS_ID}_1"]  # nothing written


def test_ship_refuses_a_folder_that_is_not_a_run(tmp_path: Path) -> None:
    args = ["-m", "sb3_marl.ship_pretrained", str(tmp_path / "nope"), "--command", "python train.py", "--root", str(tmp_path)]
    assert_refused(run_entry(args, tmp_path), tmp_path, must_mention="is not a folder")
