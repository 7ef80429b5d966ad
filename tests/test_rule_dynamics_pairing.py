"""``--attacker rule_dynamics``: the rule heading played by attacker agents of the learned-attacker game."""

from __future__ import annotations

import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import rule_attacker
from sb3_marl.team_evaluation import build_pairing, evaluate_pairing


def test_rule_dynamics_plays_the_rule_heading_as_agents_of_the_teams_game() -> None:
    pairing = build_pairing("DefenseAttack-2v2-v0", "rule_dynamics", "greedy", n_envs=2, seed=0)
    assert pairing.env_id == "DefenseAttackTeams-2v2-v0" and pairing.names["attacker"] == "rule_dynamics"
    obs = pairing.env.reset()
    actions, _ = pairing.policy(obs, None, np.ones(pairing.env.num_envs, dtype=bool))
    slots = pairing.env.layout.team_slots("attacker")
    np.testing.assert_allclose(actions[slots], np.stack([rule_attacker(row) for row in obs[slots]]), atol=1e-6)
    pairing.env.close()
    kinematic = build_pairing("DefenseAttackTeams-2v2-v0", "rule", "greedy", n_envs=1)
    assert kinematic.env_id == "DefenseAttack-2v2-v0"  # plain rule stays the kinematic game
    kinematic.env.close()
    summary = evaluate_pairing("DefenseAttack-2v2-v0", "rule_dynamics", "random", n_episodes=20, seed=1)
    assert summary["episodes"] == 20 and summary["attacker"] == "rule_dynamics" and summary["MHR"] > 0
    with pytest.raises(ValueError, match=r"rule, rule_dynamics, evasive or a \.zip"):
        build_pairing("DefenseAttack-2v2-v0", "rules", "greedy")
