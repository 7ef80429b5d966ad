"""The odor grid's harder variants (egocentric observation, odor-only reward) and the ablation t-tests over them."""

from __future__ import annotations

from pathlib import Path

from sb3_marl.experiments.osl.grid import OSL_GRID, build_osl_grid
from sb3_marl.experiments.osl.report import render_table
from sb3_marl.registry import ALGOS


def _result(name: str, condition: str, success: float, steps: float) -> dict[str, object]:
    return {
        "scenario": condition,
        "paper_name": name,
        "final_eval": {"success": success, "steps": steps, "efficiency": 0.7, "collisions": 0.0},
        "train_wall_time_s": 60.0,
        "timesteps": 151552,
    }


def test_variant_rows_pass_their_env_options_to_the_run() -> None:
    runs, missing = build_osl_grid(["avwppo_ego", "ppo_odor"], ["low"], [0], ALGOS)
    assert not missing
    argv = {spec.row.name: " ".join(spec.argv(Path("out"))) for spec in runs}
    assert 'observation:"egocentric"' in argv["avwppo_ego"] and "wind_obs:true" in argv["avwppo_ego"]
    assert 'reward_mode:"odor_only"' in argv["ppo_odor"] and "wind_obs:false" in argv["ppo_odor"]
    assert OSL_GRID["avwppo_ego"].hyperparams == OSL_GRID["avwppo"].hyperparams


def test_ablation_ttests_pair_each_avwppo_row_with_the_variant_of_its_own_task(tmp_path: Path) -> None:
    results = [_result("avwppo_ego", "medium", 1.0, 40.0 + seed) for seed in range(3)] + [
        _result("ppo_ego", "medium", 0.9, 70.0 + 2 * seed) for seed in range(3)
    ]
    results += [_result("avwppo", "medium", 1.0, 38.0 + seed) for seed in range(2)]
    table = render_table("t", results, tmp_path, ["medium"], ["avwppo", "avwppo_ego", "ppo_ego", "ppo"])
    rows = [line for line in table.splitlines() if line.startswith("| medium |")]
    # Only the pair with both sides present; Δ = AVW-PPO minus the variant: +10 pp SR, 41 - 72 = -31 steps.
    assert rows == [rows[0]] and "| AVW-PPO (egocentric) | PPO (egocentric) | +10 |" in rows[0]
    assert "| -31 |" in rows[0] and "*" in rows[0]
    assert "| AVW-PPO (egocentric) | 3 |" in table and "| PPO (egocentric) | 3 |" in table
