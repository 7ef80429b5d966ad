"""Q-filtered behaviour cloning in MADDPG's actor loss (``bc_policy`` / ``bc_weight``, Nair et al. 2018 eq. 5)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import rule_attacker
from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.q_filter import q_filtered_bc_loss
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.behaviour_cloning import CloneError

ENV_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 16,
    "batch_size": 16,
    "train_freq": 4,
    "buffer_size": 4000,
    "policy_kwargs": {"net_arch": [32, 32], "deterministic_action": "softmax"},
}


def test_the_filter_keeps_only_samples_where_the_reference_is_rated_higher() -> None:
    """Samples whose reference action the critic rates at or below the actor's own add nothing to the loss and get
    no gradient; the others add their cross-entropy."""
    logits = th.zeros(2, 2, 5, requires_grad=True)
    reference = th.tensor([1.0, 0, 0, 0, 0]).expand(2, 2, 5)
    q_reference = th.tensor([[1.0, 0.0], [2.0, -1.0]])
    q_policy = th.tensor([[0.0, 0.0], [1.0, 0.0]])  # kept: (0, 0) and (1, 0); tie and lower dropped
    loss, share = q_filtered_bc_loss(logits, reference, q_reference, q_policy)
    loss.backward()
    assert share.item() == pytest.approx(0.5)
    assert loss.item() == pytest.approx(0.5 * np.log(5))  # two of four samples, each CE = log 5 at uniform logits
    assert logits.grad is not None
    kept = logits.grad[[0, 1], [0, 0]]
    dropped = logits.grad[[0, 1], [1, 1]]
    assert th.all(dropped == 0) and th.all(kept[:, 0] < 0) and th.all(kept[:, 1:] > 0)


def test_the_filter_weights_active_agents_only() -> None:
    """With weights (the active agents), an inactive sample adds nothing even where the reference is rated higher."""
    logits = th.zeros(1, 2, 5, requires_grad=True)
    reference = th.full((1, 2, 5), 0.2)
    weight = th.tensor([[1.0, 0.0]])
    loss, share = q_filtered_bc_loss(logits, reference, th.ones(1, 2), th.zeros(1, 2), weight)
    loss.backward()
    assert share.item() == pytest.approx(1.0) and loss.item() == pytest.approx(np.log(5))
    assert logits.grad is not None and th.all(logits.grad[0, 1] == 0)


def trainer(attacker: dict[str, Any], seed: int = 3) -> TeamTrainer:
    specs = {
        "attacker": TeamModelSpec(MADDPG, {**TINY, **attacker}, "maddpg"),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=4, seed=seed), specs, seed=seed)


def test_team_run_labels_replayed_observations_with_the_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    """The trainer gives the attackers (only) the rule's actions for any batch of their observations, and a short
    run adds the term to every actor update, on the rule's labels of the sampled batch."""
    run = trainer({"bc_policy": "rule", "bc_weight": 2.0})
    attacker = run.models["attacker"]
    assert isinstance(attacker, MADDPG) and attacker.bc_labeller is not None
    shape = attacker.observation_space.shape
    assert shape is not None
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(6, 2, shape[0]))).float()
    labels = attacker.bc_labeller(obs)
    expected = np.stack([rule_attacker(row) for row in obs.reshape(12, -1).numpy()]).reshape(6, 2, 5)
    np.testing.assert_allclose(labels.numpy(), expected, atol=1e-6)
    defender = run.models["defender"]
    assert isinstance(defender, MADDPG) and defender.bc_labeller is None
    calls: list[tuple[th.Tensor, float]] = []

    def spy(logits: th.Tensor, reference: th.Tensor, *rest: Any) -> tuple[th.Tensor, th.Tensor]:
        loss, share = q_filtered_bc_loss(logits, reference, *rest)
        calls.append((reference, float(share)))
        return loss, share

    monkeypatch.setattr("sb3_marl.maddpg.maddpg.q_filtered_bc_loss", spy)
    run.learn(800)
    run.close()
    assert calls and len(calls) == attacker._n_updates
    assert all(0.0 <= share <= 1.0 for _, share in calls)
    assert all(th.allclose(reference.sum(-1), th.ones(())) for reference, _ in calls)  # simplex labels


def test_the_term_pulls_the_actor_towards_the_rule() -> None:
    """With a heavy cloning term whose filter always passes (the critic, where the filter asks it, rates the rule's
    action far above any other), training moves the actor onto the rule; without the term it stays far from it."""

    def rule_gap(model: MADDPG) -> float:
        env = make_vec_env(ENV_ID, n_envs=4, seed=11)
        slots = env.layout.team_slots("attacker")
        obs = env.reset()
        actions, _ = model.predict(obs[slots], deterministic=True)
        env.close()
        return float(np.abs(actions - np.stack([rule_attacker(row) for row in obs[slots]])).sum(axis=1).mean())

    def rate_the_reference_highest(model: MADDPG) -> None:
        critic = model.policy.critic
        original = critic.own_action_q

        def own_action_q(obs: th.Tensor, actions: th.Tensor, own: th.Tensor, *rest: Any) -> th.Tensor:
            value = original(obs, actions, own, *rest)
            if model.bc_labeller is None or th.is_grad_enabled():
                return value  # the actor's own Q term keeps the real critic
            return value - 1e3 * (own - model.bc_labeller(obs)).abs().sum(-1)

        critic.own_action_q = own_action_q  # type: ignore[method-assign,assignment]

    gaps = {}
    for bc in (False, True):
        run = trainer({"bc_policy": "rule", "bc_weight": 50.0} if bc else {}, seed=4)
        attacker = run.models["attacker"]
        assert isinstance(attacker, MADDPG)
        rate_the_reference_highest(attacker)
        run.learn(12000)
        gaps[bc] = rule_gap(attacker)
        run.close()
    assert gaps[True] < 0.3 < gaps[False], gaps


def test_bc_policy_errors_name_the_fix() -> None:
    """An unknown policy, a non-positive weight, and a model trained outside team training say what to change."""
    with pytest.raises(CloneError, match=r"bc_policy.*unknown policy 'nope'"):
        trainer({"bc_policy": "nope"})
    with pytest.raises(ValueError, match="bc_weight must be > 0"):
        trainer({"bc_policy": "rule", "bc_weight": 0.0})
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, **{**TINY, "bc_policy": "rule"})
    with pytest.raises(RuntimeError, match="team trainer supplies"):
        model.learn(200)
    env.close()
