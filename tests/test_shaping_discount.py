"""Shaping discounts are the learner's gamma (:mod:`sb3_marl.common.shaping_discount`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from hostile import REPO, assert_refused, run_entry

import envs  # noqa: F401  (registers the ids)
from sb3_marl.cli.args import check_names
from sb3_marl.cli.train import build_parser
from sb3_marl.cli.train_teams import read_teams_config, train_teams
from sb3_marl.common.shaping_discount import ShapingDiscountError, fill_shaping_discounts, learner_gamma, shaping_discounts
from sb3_marl.config import ConfigError
from sb3_marl.registry import ALGOS
from sb3_marl.teams.schema import load_team_hyperparams

ROOT = Path(__file__).resolve().parents[1]
TEAMS_FILE = ROOT / "zoo_configs" / "teams.yml"
TEAMS_ID = "DefenseAttackTeams-2v2-v0"  # its block: gamma 0.95 for both teams
WAREHOUSE_ID = "Warehouse-Small-5-v0"


def teams(env_kwargs: dict[str, Any], **overrides: Any) -> Any:
    return load_team_hyperparams(TEAMS_FILE, TEAMS_ID, ALGOS, overrides={"env_kwargs": env_kwargs, **overrides})


def test_the_envs_declare_their_shaping_discounts() -> None:
    assert shaping_discounts(TEAMS_ID) == {"attacker_shaping_gamma": ("attacker", None)}
    assert shaping_discounts(WAREHOUSE_ID) == {"shaping_gamma": (None, "geodesic_shaping")}
    assert shaping_discounts("mpe2/simple_spread_v3") == {} and shaping_discounts("NoSuchEnv-v0") == {}


def test_team_runs_take_the_attackers_gamma() -> None:
    """``auto`` becomes the attackers' gamma (theirs, not the defenders'), in the run's env kwargs and its saved block;
    an equal value is kept; no value (or 0) stays no shaping; another value is refused in one line."""
    assert teams({"attacker_shaping_gamma": "auto"}).env_kwargs["attacker_shaping_gamma"] == 0.95
    config = teams({"attacker_shaping_gamma": "auto"}, **{"attacker.gamma": 0.9})
    assert config.env_kwargs["attacker_shaping_gamma"] == 0.9 == config.saved["env_kwargs"]["attacker_shaping_gamma"]
    assert teams({"attacker_shaping_gamma": 0.95}).env_kwargs["attacker_shaping_gamma"] == 0.95
    assert "attacker_shaping_gamma" not in teams({}).env_kwargs
    assert teams({"attacker_shaping_gamma": 0.0}).env_kwargs["attacker_shaping_gamma"] == 0.0
    message = (
        r"teams\.yml: block 'DefenseAttackTeams-2v2-v0', key 'env_kwargs': attacker_shaping_gamma=0\.9 discounts the "
        r"potential-based shaping of the attacker team and must be its learner's gamma 0\.95: set "
        r"attacker_shaping_gamma: 0\.95 or auto$"
    )
    with pytest.raises(ConfigError, match=message):
        teams({"attacker_shaping_gamma": 0.9})


def test_train_teams_refuses_another_discount_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "--algo",
        "teams",
        "--env",
        TEAMS_ID,
        "-n",
        "64",
        "-f",
        str(tmp_path),
        "--env-kwargs",
        "attacker_shaping_gamma:0.5",
    ]
    with pytest.raises(SystemExit) as exit_info:
        train_teams(build_parser(), build_parser().parse_args(argv))
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(err) == 1
    assert "attacker_shaping_gamma=0.5" in err[0] and "gamma 0.95" in err[0]
    assert not any(tmp_path.iterdir())  # refused before the run folder is made


def test_auto_on_the_command_line_passes_the_env_check() -> None:
    """``--env-kwargs attacker_shaping_gamma:auto`` (how a study row passes env kwargs): the command line's env check
    builds the env with a placeholder, and the run's env kwargs get the attackers' gamma."""
    parser = build_parser()
    argv = [
        "--algo",
        "teams",
        "--env",
        TEAMS_ID,
        "--env-kwargs",
        "attacker_shaping_gamma:auto",
        "-params",
        "attacker.gamma:0.9",
    ]
    args = parser.parse_args(argv)
    check_names(parser, args, check_algo=False)
    assert read_teams_config(args).env_kwargs["attacker_shaping_gamma"] == 0.9
    assert args.env_kwargs == {"attacker_shaping_gamma": "auto"}  # args.yml keeps what was asked for


def test_a_single_learner_fills_the_warehouse_discount() -> None:
    """With ``geodesic_shaping`` on, ``shaping_gamma`` is filled from the learner's gamma (its algorithm's default when
    the config sets none); without the switch nothing is filled."""
    gamma = learner_gamma(ALGOS["maddpg"], {})
    assert gamma == 0.95 and learner_gamma(ALGOS["ppo"], {}) == 0.99 and learner_gamma(ALGOS["ppo"], {"gamma": 0.9}) == 0.9

    def every(team: str | None) -> float | None:
        return gamma

    on = {"geodesic_shaping": True}
    assert fill_shaping_discounts(WAREHOUSE_ID, on, every) == {**on, "shaping_gamma": 0.95}
    assert fill_shaping_discounts(WAREHOUSE_ID, {**on, "shaping_gamma": "auto"}, every) == {**on, "shaping_gamma": 0.95}
    assert fill_shaping_discounts(WAREHOUSE_ID, {"geodesic_obs": True}, every) == {"geodesic_obs": True}
    with pytest.raises(ShapingDiscountError, match=r"^--env-kwargs: shaping_gamma=0\.99 .*every agent.*0\.95 or auto"):
        fill_shaping_discounts(WAREHOUSE_ID, {**on, "shaping_gamma": 0.99}, every, where="--env-kwargs")
    with pytest.raises(ShapingDiscountError, match=r"whose algorithm has no gamma"):
        fill_shaping_discounts(WAREHOUSE_ID, on, lambda team: None)


def test_train_py_fills_the_warehouse_discount_and_refuses_another(tmp_path: Path) -> None:
    """``train.py`` (one learner): ``geodesic_shaping:true`` alone is saved with the config's gamma; another is refused."""
    common = [str(REPO / "train.py"), "--algo", "mappo", "--env", "Warehouse-Small-5-v0", "-n", "1000", "-f", "logs"]
    common += ["--eval-freq", "-1", "-params", "n_steps:25", "batch_size:125"]
    outcome = run_entry([*common, "--env-kwargs", "geodesic_shaping:true"], tmp_path)
    assert outcome.returncode == 0, outcome.describe()
    (config_file,) = (tmp_path / "logs" / "mappo").glob("*/Warehouse-Small-5-v0/config.yml")
    assert "shaping_gamma: 0.95" in config_file.read_text()  # zoo_configs/mappo.yml's Warehouse gamma
    refused = run_entry([*common, "--env-kwargs", "geodesic_shaping:true", "shaping_gamma:0.9"], tmp_path)
    line = assert_refused(refused, tmp_path, must_mention="--env-kwargs")
    assert "shaping_gamma=0.9" in line and "0.95" in line
