"""``--algo teams --resume``: the horizon is the run's own (its args.yml ``-n`` and its checkpoint's)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest
import yaml

import envs  # noqa: F401  (registers the ids)
from sb3_marl.cli.run_inputs import RunInputError
from sb3_marl.cli.train import build_parser
from sb3_marl.cli.train_teams import run_teams, train_teams

ENV_ID = "DefenseAttackTeams-2v2-v0"
K = 32 * 8  # agent-steps: 2 copies x 4 agents x 32 env steps
PARAMS = [
    *("n_envs:2", "attacker.learning_starts:32", "defender.learning_starts:32", "attacker.batch_size:16"),
    *("defender.batch_size:16", "attacker.buffer_size:1000", "defender.buffer_size:1000"),
    *("attacker.policy_kwargs:{net_arch: [16]}", "defender.policy_kwargs:{net_arch: [16]}", "defender.frozen:true"),
]


def team_args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["--algo", "teams", "--env", ENV_ID, "--seed", "1", *argv, "-params", *PARAMS])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny team run with frozen defenders and a checkpoint every ``K`` agent-steps."""
    logs = tmp_path_factory.mktemp("logs")
    run = run_teams(team_args("-n", str(2 * K), "-f", str(logs), "--save-freq", str(K)))
    assert run.trainer.frozen == {"defender"}
    return run.save_path


def test_resume_with_another_horizon_is_refused_before_any_file_changes(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A resume (as ``run_teams`` of a study does it) asking for another ``-n`` than the run's args.yml: one line
    naming both, exit 2 from ``train_teams``, and the run folder untouched (command.txt not appended)."""
    command = (run_dir / ENV_ID / "command.txt").read_text()
    args = team_args("-n", str(3 * K), "--resume", str(run_dir))
    with pytest.raises(RunInputError, match=rf"-n {3 * K} differs from the run's -n {2 * K} \(.*args\.yml\)"):
        run_teams(args)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        train_teams(build_parser(), args)
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(err) == 1 and "differs from the run's -n" in err[0]
    assert (run_dir / ENV_ID / "command.txt").read_text() == command


def test_resume_against_an_edited_args_file_names_the_checkpoint(run_dir: Path, tmp_path: Path) -> None:
    """args.yml edited to the new ``-n``: the checkpoint's recorded horizon still disagrees, and the message says so."""
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    saved = yaml.safe_load((copy / ENV_ID / "args.yml").read_text())
    (copy / ENV_ID / "args.yml").write_text(yaml.safe_dump({**saved, "n_timesteps": 3 * K}))
    with pytest.raises(RunInputError, match=rf"manifest\.json records a horizon of {2 * K} agent-steps, the run's -n {3 * K}"):
        run_teams(team_args("-n", str(3 * K), "--resume", str(copy)))


def test_resume_with_the_run_horizon_keeps_the_team_frozen(run_dir: Path) -> None:
    """The same ``-n``: the finished run resumes with nothing left to train, its defenders frozen again."""
    again = run_teams(team_args("-n", str(2 * K), "--resume", str(run_dir)))
    assert again.resumed_from == 2 * K and again.trainer.frozen == {"defender"}
    assert again.trainer.models["defender"]._n_updates == 0
