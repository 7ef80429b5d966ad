"""The evasive scripted attackers (``envs/defense_attack/policies.py``) and the ``evasion`` experiment."""

from __future__ import annotations

import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import direction_to_simplex, evasive_directions, evasive_policy, rule_attacker
from envs.defense_attack.scenario import DefenseAttackConfig
from sb3_marl.experiments.table3 import evasion

N, M = 2, 2
CONFIG = DefenseAttackConfig(n_attackers=N, n_defenders=M, attacker_policy="learned")


def _attacker_row(own: tuple[float, float], defenders: list[tuple[float, float]]) -> np.ndarray:
    """An attacker observation (Appendix A) at rest at ``own``, the other attacker far away, defenders at rest."""
    row = np.zeros(CONFIG.obs_dim, dtype=np.float32)
    row[0:2] = own
    row[4:6] = (own[0] + 5.0, own[1])  # self - other attacker
    for k, defender in enumerate(defenders):
        row[8 + 4 * k : 10 + 4 * k] = (own[0] - defender[0], own[1] - defender[1])
    return row


def test_without_a_defender_near_the_evasive_attacker_plays_the_rule() -> None:
    row = _attacker_row((0.6, 0.5), [(-0.6, -0.6), (0.6, -0.8)])
    action = direction_to_simplex(evasive_directions(row[None], N, M, radius=0.35, weight=4.0))[0]
    np.testing.assert_allclose(action, rule_attacker(row), atol=1e-6)


def test_a_defender_on_the_path_deflects_the_heading() -> None:
    row = _attacker_row((0.8, 0.0), [(0.6, 0.05), (-0.9, -0.9)])  # a defender just ahead, slightly to one side
    away = evasive_directions(row[None], N, M, radius=0.5, weight=1.5, tangent=0.0)[0]
    around = evasive_directions(row[None], N, M, radius=0.5, weight=1.5, tangent=1.0)[0]
    assert away[1] < 0 and around[1] < 0  # both turn away from the defender's side (it sits at y = +0.05)
    assert around[0] < 0  # going around keeps heading at the zone (x decreasing)
    assert away[0] > around[0]  # going away loses more of the heading than going around
    with_weight = evasive_directions(row[None], N, M, radius=0.5, weight=4.0, tangent=0.0)[0]
    assert with_weight[1] < away[1]  # a larger weight deflects more


def test_evasive_policy_acts_on_attacker_slots_only() -> None:
    rows = np.stack([_attacker_row((0.8, 0.0), [(0.6, 0.05), (-0.9, -0.9)])] * 2 + [np.ones(CONFIG.obs_dim)] * 2)
    actions = evasive_policy(CONFIG, rows, ["attacker", "attacker", "defender", "defender"], radius=0.5)
    np.testing.assert_allclose(actions[:2], direction_to_simplex(evasive_directions(rows[:2], N, M, radius=0.5)))
    assert (actions[2:].argmax(axis=1) == 4).all()  # defender slots stop


def test_tuning_picks_the_grid_point_with_the_highest_mhr(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(evasion, "EVASION_GRID", {"radius": (0.35,), "weight": (0.0, 50.0), "tangent": (0.0,)})
    params, trials = evasion.tune("random", "2v2", episodes=40)
    assert [t["weight"] for t in trials] == [0.0, 50.0]
    assert params["weight"] == max(trials, key=lambda t: t["MHR"])["weight"]
    assert trials[0]["MHR"] != trials[1]["MHR"]  # the two points play differently


def test_markdown_reports_the_paired_gain() -> None:
    seeds = [
        {
            "seed": s,
            "rule": {"MHR": 0.04, "MSR": 0.2},
            "rule_dynamics": {"MHR": r, "MSR": 0.2},
            "evasive": {"MHR": e, "MSR": 0.3},
        }
        for s, (r, e) in enumerate([(0.04, 0.06), (0.05, 0.08), (0.06, 0.07)])
    ]
    scenario = {"scenario": "5v3", "params": {"radius": 0.5, "weight": 0.5, "tangent": 0.0}, "seeds": seeds, "episodes": 1000}
    text = evasion.render_markdown([scenario])
    assert "| 5v3 | 1 | 4.00% (20.0%) | 5.00% (20.0%) | 8.00% (30.0%) |" in text
    assert "| 5v3 | 0.5, 0.5, 0 | +2.00 ± 0.82 pp |" in text
