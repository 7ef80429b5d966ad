"""``--attacker rule_dynamics|evasive``: scripted headings played by attacker agents of the learned-attacker game."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import direction_to_simplex, evasive_directions, rule_attacker
from sb3_marl.team_evaluation import build_pairing, evaluate_pairing


def _rule_actions(rows: np.ndarray) -> np.ndarray:
    return np.stack([rule_attacker(row) for row in rows])


def _evasive_actions(rows: np.ndarray) -> np.ndarray:
    return direction_to_simplex(evasive_directions(rows, 2, 2))


@pytest.mark.parametrize(("attacker", "expected"), [("rule_dynamics", _rule_actions), ("evasive", _evasive_actions)])
def test_scripted_attackers_play_as_agents_of_the_teams_game(attacker: str, expected: Callable[..., np.ndarray]) -> None:
    pairing = build_pairing("DefenseAttack-2v2-v0", attacker, "greedy", n_envs=2, seed=0)
    assert pairing.env_id == "DefenseAttackTeams-2v2-v0" and pairing.names["attacker"] == attacker
    obs = pairing.env.reset()
    actions, _ = pairing.policy(obs, None, np.ones(pairing.env.num_envs, dtype=bool))
    slots = pairing.env.layout.team_slots("attacker")
    np.testing.assert_allclose(actions[slots], expected(obs[slots]), atol=1e-6)
    pairing.env.close()
    summary = evaluate_pairing("DefenseAttack-2v2-v0", attacker, "random", n_episodes=20, seed=1)
    assert summary["episodes"] == 20 and summary["attacker"] == attacker and summary["MHR"] > 0


def test_the_plain_rule_stays_kinematic_and_unknown_attackers_are_refused() -> None:
    kinematic = build_pairing("DefenseAttackTeams-2v2-v0", "rule", "greedy", n_envs=1)
    assert kinematic.env_id == "DefenseAttack-2v2-v0"  # plain rule stays the kinematic game
    kinematic.env.close()
    with pytest.raises(ValueError, match=r"rule, rule_dynamics, evasive or a \.zip"):
        build_pairing("DefenseAttack-2v2-v0", "rules", "greedy")
