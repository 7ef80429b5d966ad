"""``crossplay --deterministic-action``: which deterministic action the MADDPG zips of a cross-play act with."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.table2.grid import TUNED_GAME
from sb3_marl.maddpg import MADDPG
from sb3_marl.team_evaluation import build_pairing
from sb3_marl.teams import TeamModelSpec, TeamTrainer

TINY: dict[str, Any] = {"learning_starts": 32, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16]}}


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished ``maddpg_tuned`` 2v2 team run (seed 0): attackers softmax, defenders argmax (their policy_kwargs)."""
    root = tmp_path_factory.mktemp("results")
    run_dir = root / "runs" / "teams_maddpg_tuned_2v2_s0"
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0, env_kwargs=dict(TUNED_GAME))
    defender = {**TINY, "policy_kwargs": {"net_arch": [16], "deterministic_action": "argmax"}}
    specs = {"attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"), "defender": TeamModelSpec(MADDPG, defender, "maddpg")}
    trainer = TeamTrainer(env, specs, seed=0)
    trainer.learn(2 * 4 * 40)
    zips = trainer.save(run_dir / "train", "DefenseAttackTeams-2v2-v0")
    trainer.close()
    result = {
        "paper_name": "maddpg_tuned",
        "scenario": "2v2",
        "seed": 0,
        "model_paths": {t: str(p.relative_to(run_dir)) for t, p in zips.items()},
    }
    (run_dir / "result.json").write_text(json.dumps(result))
    return root


def test_build_pairing_overrides_the_zips_deterministic_action(results: Path) -> None:
    """Without an override each zip keeps its own action; with one, every MADDPG zip acts with it."""
    train = results / "runs" / "teams_maddpg_tuned_2v2_s0" / "train"
    att, dfn = train / "DefenseAttackTeams-2v2-v0_attacker.zip", train / "DefenseAttackTeams-2v2-v0_defender.zip"
    own = build_pairing("DefenseAttack-2v2-v0", att, dfn, n_envs=1)
    assert {t: m.policy.deterministic_action for t, m in own.policy.sides.items()} == {
        "attacker": "softmax",
        "defender": "argmax",
    }
    for action in ("softmax", "argmax"):
        pairing = build_pairing("DefenseAttack-2v2-v0", att, dfn, n_envs=1, deterministic_action=action)
        assert {m.policy.deterministic_action for m in pairing.policy.sides.values()} == {action}
        pairing.env.close()
    own.env.close()


def test_build_pairing_overrides_one_team_s_action(results: Path) -> None:
    """A mapping ``team -> action`` overrides those teams only; an unknown team is refused by name."""
    train = results / "runs" / "teams_maddpg_tuned_2v2_s0" / "train"
    att, dfn = train / "DefenseAttackTeams-2v2-v0_attacker.zip", train / "DefenseAttackTeams-2v2-v0_defender.zip"
    pairing = build_pairing("DefenseAttack-2v2-v0", att, dfn, n_envs=1, deterministic_action={"defender": "softmax"})
    assert {t: m.policy.deterministic_action for t, m in pairing.policy.sides.items()} == {
        "attacker": "softmax",
        "defender": "softmax",
    }
    pairing.env.close()
    pairing = build_pairing("DefenseAttack-2v2-v0", att, dfn, n_envs=1, deterministic_action={"attacker": "argmax"})
    assert {t: m.policy.deterministic_action for t, m in pairing.policy.sides.items()} == {
        "attacker": "argmax",
        "defender": "argmax",
    }
    pairing.env.close()
    with pytest.raises(ValueError, match=r"unknown team\(s\) \['defenders'\]"):
        build_pairing("DefenseAttack-2v2-v0", att, dfn, n_envs=1, deterministic_action={"defenders": "argmax"})


def test_crossplay_records_the_action_and_keeps_each_variant(results: Path) -> None:
    """Default: ``<pairing>.json`` with each zip's own action recorded; ``--deterministic-action argmax`` / ``softmax``:
    ``<pairing>_<action>.json`` beside them (the default files untouched), every MADDPG zip with that action;
    crossplay.md has one row per variant, naming the action."""
    common = ["--methods", "maddpg_tuned", "--scenarios", "2v2", "--seeds", "1", "--results", str(results)]
    common += ["--eval-episodes", "4"]
    cache = results / "crossplay"
    assert experiments_main(["crossplay", *common]) == 0
    own = {p.name: json.loads(p.read_text()) for p in cache.glob("*.json")}
    assert sorted(own) == [f"maddpg_tuned_2v2_s0_{k}.json" for k in ("att_vs_greedy", "def_vs_own", "def_vs_rule")]
    assert own["maddpg_tuned_2v2_s0_def_vs_own.json"]["deterministic_action"] == {"attacker": "softmax", "defender": "argmax"}
    assert own["maddpg_tuned_2v2_s0_def_vs_rule.json"]["deterministic_action"] == {"defender": "argmax"}
    assert all(data["deterministic_action_override"] is None for data in own.values())
    text = (results / "crossplay.md").read_text()
    assert "| own: attacker softmax, defender argmax | 1 |" in text and "| softmax | 1 |" not in text

    for action in ("softmax", "argmax"):
        assert experiments_main(["crossplay", *common, "--deterministic-action", action]) == 0
        played = {p.name: json.loads(p.read_text()) for p in cache.glob(f"*_{action}.json")}
        assert len(played) == 3
        for data in played.values():
            assert set(data["deterministic_action"].values()) == {action} and data["deterministic_action_override"] == action
    assert {name: json.loads((cache / name).read_text()) for name in own} == own  # the default files are kept
    text = (results / "crossplay.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| 2v2 |")]
    assert [row.split(" | ")[2] for row in rows] == ["own: attacker softmax, defender argmax", "softmax", "argmax"]
    assert "crossplay/<method>_<scenario>_s<seed>_<pairing>[_<action>].json" in text


def test_evaluate_cli_takes_the_deterministic_action(results: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m sb3_marl.evaluate --attacker ... --defender ... --deterministic-action argmax|softmax``."""
    from sb3_marl.cli.evaluate import main as evaluate_main

    train = results / "runs" / "teams_maddpg_tuned_2v2_s0" / "train"
    dfn = train / "DefenseAttackTeams-2v2-v0_defender.zip"
    seen = {}
    for action in (None, "softmax"):
        flags = ["--env", "DefenseAttack-2v2-v0", "--attacker", "rule", "--defender", str(dfn), "-n", "2", "--json"]
        evaluate_main(flags + (["--deterministic-action", action] if action else []))
        seen[action] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["deterministic_action"]
    assert seen == {None: {"defender": "argmax"}, "softmax": {"defender": "softmax"}}
