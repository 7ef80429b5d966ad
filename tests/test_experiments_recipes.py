"""Table 3's rows as recipes: the same rows as before the recipes (read through the overrides changed since), the
shaping discount from the team's gamma, and a new variant that is one recipe line and runs end to end."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sb3_marl.config import load_team_hyperparams
from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.table2.grid import SCENARIOS
from sb3_marl.experiments.table3.former import current_overrides
from sb3_marl.experiments.table3.recipes import Recipe
from sb3_marl.experiments.table3.rows import (
    COLD_DEFENDERS,
    MASK,
    RECIPES,
    SHAPED,
    TABLE3_METHODS,
    TEAM_ROWS,
    WARM,
    WARM_STARTS,
    team_rows,
)
from sb3_marl.registry import ALGOS
from sb3_marl.team_evaluation import teams_env_id

ROOT = Path(__file__).resolve().parents[1]
#: The rows as they were written by hand before the recipes (names, labels, overrides, notes, warm starts).
SNAPSHOT = json.loads((ROOT / "tests" / "data" / "table3_rows.json").read_text())
#: The notes' words changed since, with the overrides (the frozen defenders' ``frozen: true``, ``see_opponents``'s
#: new name; :mod:`sb3_marl.experiments.table3.former`): snapshot words -> today's.
NOTE_EDITS = {
    "(`critic_warmup` longer than the run), so the learned": "(`frozen: true`: it plays, sampling as in training, and "
    "never learns), so the learned",
    "`see_opponents: false`": "`critic_sees_opponents: false`",
}
TUNED_GAMMA = 0.95  # the tuned attackers' gamma in zoo_configs/teams.yml, which the old rows copied by hand


def _config(name: str, scenario: str, env_kwargs: dict[str, object]) -> dict[str, Any]:
    """The team run's configuration of a row, as ``run_teams`` reads it (the grid adds the warm start's zip)."""
    row = TEAM_ROWS[name]
    overrides = {**row.hyperparams, "env_kwargs": env_kwargs}
    if name in WARM_STARTS:
        overrides["defender.init_actor_from"] = "table2.zip"
    run = load_team_hyperparams(
        ROOT / "zoo_configs" / "teams.yml",
        teams_env_id(scenario),
        ALGOS,
        team_names=["attacker", "defender"],
        overrides=overrides,
    )
    return run.saved


def test_the_recipes_make_the_rows_written_before_them() -> None:
    assert list(TEAM_ROWS) == list(SNAPSHOT["rows"]) and TABLE3_METHODS == tuple(SNAPSHOT["table3_methods"])
    assert WARM_STARTS == SNAPSHOT["warm_starts"] and list(WARM_STARTS) == list(SNAPSHOT["warm_starts"])
    for name, before in SNAPSHOT["rows"].items():
        before = {**before, "hyperparams": current_overrides(before["hyperparams"])}
        for old, new in NOTE_EDITS.items():
            before["note"] = before["note"].replace(old, new)
        row = TEAM_ROWS[name]
        shaped = {key: TUNED_GAMMA if value == "auto" else value for key, value in row.env_kwargs.items()}
        after = {
            "label": row.label,
            "algo": row.algo,
            "config": row.config,
            "hyperparams": dict(row.hyperparams),
            "env_kwargs": shaped,
            "note": row.note,
        }
        assert after == before, name


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_shaped_rows_take_the_discount_from_the_attackers_gamma(scenario: str) -> None:
    shaped = [name for name, row in TEAM_ROWS.items() if "attacker_shaping_gamma" in row.env_kwargs]
    assert len(shaped) == 16
    for name in shaped:
        assert TEAM_ROWS[name].env_kwargs["attacker_shaping_gamma"] == "auto"
        filled = _config(name, scenario, dict(TEAM_ROWS[name].env_kwargs))
        assert filled["env_kwargs"]["attacker_shaping_gamma"] == filled["teams"]["attacker"]["gamma"] == TUNED_GAMMA
        by_hand = {**TEAM_ROWS[name].env_kwargs, "attacker_shaping_gamma": TUNED_GAMMA}
        assert filled == _config(name, scenario, by_hand)  # the same run as with the hand copy


def test_two_recipes_of_one_name_are_refused() -> None:
    with pytest.raises(ValueError, match="two recipes make the row 'maddpg_tuned_pg'"):
        team_rows((*RECIPES, Recipe(WARM, reward=SHAPED, note="again")))


def test_a_new_variant_is_one_recipe_line_and_runs_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = team_rows((*RECIPES, Recipe(COLD_DEFENDERS, reward=SHAPED, terms=(MASK,), base="maddpg_tuned")))
    (name,) = set(rows) - set(TEAM_ROWS)
    row = rows[name]
    assert name == "maddpg_tuned_mask_cold" and row.config == "tuned, attackers shaped and masked"
    assert row.hyperparams == {"attacker.mask_inactive_agents": True} and name not in WARM_STARTS
    assert row.note == f"as `maddpg_tuned`, but {SHAPED.note}; and {MASK.note}"
    monkeypatch.setitem(TEAM_ROWS, name, row)
    results = tmp_path / "results"
    argv = ["table3", "--methods", name, "--scenarios", "2v2", "--seeds", "1", "--timesteps", "800"]
    assert experiments_main([*argv, "--eval-episodes", "8", "--window", "20", "--results", str(results)]) == 0
    result = json.loads((results / "runs" / f"teams_{name}_2v2_s0" / "result.json").read_text())
    assert result["paper_name"] == name and result["hyperparams"]["attacker.mask_inactive_agents"] is True
    assert result["env_kwargs"]["attacker_shaping_gamma"] == TUNED_GAMMA  # filled from the attackers' gamma
    assert result["config_yml"]["teams"]["attacker"]["mask_inactive_agents"] is True
    assert f"| 2v2 | MADDPG | MADDPG | {row.config} | 1 |" in (results / "table3.md").read_text()
