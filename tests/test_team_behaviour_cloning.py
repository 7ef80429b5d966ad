"""Behaviour-cloning start of a team's actor from a scripted policy of the env (``clone_policy`` / ``clone_steps``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack.policies import rule_attacker
from sb3_marl import make_vec_env
from sb3_marl.config import ConfigError, load_team_hyperparams
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.actor_terms import QFilteredCloning
from sb3_marl.maddpg.q_filter import q_filtered_bc_loss
from sb3_marl.registry import ALGOS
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


def trainer(clone: tuple[str, int] | None, seed: int = 5, monitor_dir: str | None = None) -> TeamTrainer:
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg", clone=clone),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=4, seed=seed, monitor_dir=monitor_dir), specs, seed=seed)


def rule_gap(model: MADDPG, seed: int) -> float:
    """:return: mean L1 distance between the model's deterministic attacker actions and the rule's, on observations
    of an env the fit never saw (other seed, random play)"""
    env = make_vec_env(ENV_ID, n_envs=4, seed=seed)
    slots = env.layout.team_slots("attacker")
    obs, gaps = env.reset(), []
    rng = np.random.default_rng(seed)
    for _ in range(30):
        actions, _ = model.predict(obs[slots], deterministic=True)
        rule = np.stack([rule_attacker(row) for row in obs[slots]])
        gaps.append(np.abs(actions - rule).sum(axis=1))
        obs, _, _, _ = env.step(rng.dirichlet(np.ones(5), size=len(obs)).astype(np.float32))
    env.close()
    return float(np.concatenate(gaps).mean())


def test_cloned_attackers_act_like_the_rule_before_any_learning() -> None:
    """The fitted actor plays the rule attackers' simplex actions on unseen observations, the actor target holds the
    same weights, and an uncloned actor is far from the rule."""
    cloned = trainer(("rule", 300))
    plain = trainer(None)
    attacker = cloned.models["attacker"]
    assert isinstance(attacker, MADDPG)
    fit = cloned.clones["attacker"]
    assert fit["policy"] == "rule" and fit["steps"] == 300 and fit["samples"] == 300 * 4 * 2
    assert fit["loss_after"] < fit["loss_before"] and fit["l1_after"] < 0.15
    assert rule_gap(attacker, seed=99) < 0.15
    plain_attacker = plain.models["attacker"]
    assert isinstance(plain_attacker, MADDPG) and rule_gap(plain_attacker, seed=99) > 0.6
    for name, value in attacker.policy.actor.state_dict().items():
        assert th.equal(value, attacker.policy.actor_target.state_dict()[name])
    assert cloned.clones.keys() == {"attacker"} and plain.clones == {}


def test_cloning_leaves_the_run_monitor_and_the_other_team_untouched(tmp_path: Path) -> None:
    """The data come from a copy of the env: the run's monitor file has no episode before learning, and the defenders'
    weights equal those of a run without cloning (same seed)."""
    cloned = trainer(("rule", 100), seed=2, monitor_dir=str(tmp_path))
    plain = trainer(None, seed=2)
    cloned.close()
    for file in tmp_path.glob("*.monitor.csv"):
        assert len(file.read_text().strip().splitlines()) <= 2  # the JSON header and the column names only
    for name, value in plain.models["defender"].policy.state_dict().items():
        assert th.equal(value, cloned.models["defender"].policy.state_dict()[name]), name


def test_cloning_errors(tmp_path: Path) -> None:
    """An unknown policy, a team model without logits, and config keys that conflict or are incomplete."""
    with pytest.raises(CloneError, match=r"clone_policy: unknown policy 'rules'.*rule"):
        trainer(("rules", 10))
    ppo = {
        "attacker": TeamModelSpec(PPO, {"n_steps": 8, "batch_size": 8}, "ppo", clone=("rule", 10)),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    with pytest.raises(CloneError, match=r"needs a MADDPG/DDPG model.*remove clone_policy"):
        TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=0), ppo, seed=0)

    path = tmp_path / "teams.yml"
    head = "default:\n  n_envs: 4\n  n_timesteps: 10\n  teams:\n    defender: {algo: maddpg}\n"

    def load_attacker(block: str) -> Any:
        path.write_text(head + f"    attacker: {{algo: maddpg, {block}}}\n")
        return load_team_hyperparams(path, ENV_ID, ALGOS, team_names=["attacker", "defender"])

    for block, message in (
        ("clone_steps: 100", r"clone_steps needs clone_policy"),
        ("clone_policy: rule, init_actor_from: a.zip", r"clone_policy and init_actor_from both set"),
        ("clone_policy: rule, clone_steps: 0", r"clone_steps"),
        ("clone_gradient_steps: 500", r"clone_gradient_steps needs clone_policy"),
        ("clone_policy: rule, clone_gradient_steps: 0", r"key 'clone_gradient_steps'"),
    ):
        with pytest.raises(ConfigError, match=message):
            load_attacker(block)
    config = load_attacker("clone_policy: rule")
    assert config.cloned == {"attacker": ("rule", 1000)} and "clone_policy" not in config.hyperparams["attacker"]
    assert config.saved["teams"]["attacker"]["clone_steps"] == 1000
    assert config.clone_gradient_steps == {} and "clone_gradient_steps" not in config.saved["teams"]["attacker"]
    config = load_attacker("clone_policy: rule, clone_gradient_steps: 500")
    assert config.clone_gradient_steps == {"attacker": 500} and "clone_gradient_steps" not in config.hyperparams["attacker"]
    assert config.saved["teams"]["attacker"]["clone_gradient_steps"] == 500


def test_more_clone_gradient_steps_fit_closer() -> None:
    """``clone_gradient_steps`` sets the length of the fit: on the same data, more Adam steps leave a lower held-out
    cross-entropy and L1 distance to the rule, and the figures name the steps."""

    def fit(gradient_steps: int) -> dict[str, Any]:
        specs = {
            "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg", clone=("rule", 100), clone_gradient_steps=gradient_steps),
            "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
        }
        return TeamTrainer(make_vec_env(ENV_ID, n_envs=4, seed=4), specs, seed=4).clones["attacker"]

    short, long = fit(20), fit(600)
    assert short["gradient_steps"] == 20 and long["gradient_steps"] == 600
    assert short["loss_before"] == pytest.approx(long["loss_before"])  # same data, same initial actor
    assert long["loss_after"] < short["loss_after"] and long["l1_after"] < short["l1_after"]


def test_table3_cloned_rows_are_valid_team_configs() -> None:
    """``maddpg_tuned_bc`` clones the attackers from the rule and plays their softmax; ``maddpg_tuned_bc_br`` also
    freezes the Table 2 defenders."""
    from sb3_marl.experiments.table3.grid import table2_method
    from sb3_marl.experiments.table3.rows import TEAM_ROWS

    root = Path(__file__).resolve().parents[1]
    names = ("maddpg_tuned_bc", "maddpg_tuned_bc_br", "maddpg_tuned_qf_br", "maddpg_tuned_qf", "maddpg_tuned_qf_fw")
    for name in (*names, "maddpg_tuned_ev_br", "maddpg_tuned_ev_fw", "maddpg_tuned_evc_br", "maddpg_tuned_evc_fw"):
        config = load_team_hyperparams(
            root / "zoo_configs" / "teams.yml",
            "DefenseAttackTeams-5v3-v0",
            ALGOS,
            team_names=["attacker", "defender"],
            overrides={**TEAM_ROWS[name].hyperparams, "defender.init_actor_from": "table2.zip"},  # as the grid adds
        )
        prior = "evasive" if "_ev" in name else "rule"
        close = "_evc" in name  # the close clone: more data and Adam steps, a wider actor
        assert config.cloned == {"attacker": (prior, 5000 if close else 1000)} and table2_method(name) == "maddpg_tuned"
        assert config.clone_gradient_steps == ({"attacker": 20000} if close else {})
        arch = config.hyperparams["attacker"]["policy_kwargs"]["net_arch"]
        assert arch == ({"pi": [256, 256], "qf": [64, 64]} if close else [64, 64])
        attacker, defender = config.hyperparams["attacker"], config.hyperparams["defender"]
        frozen = name.endswith("_br")
        assert attacker["critic_warmup"] == 100_000
        assert defender.get("critic_warmup") == (0 if name.endswith("_fw") else None if frozen else 100_000)
        assert attacker["policy_kwargs"]["deterministic_action"] == "softmax"
        assert (config.init_critic == {"defender"}) is name.endswith("_fw")
        assert defender.get("critic_sees_opponents", True) is not name.endswith("_fw")
        assert attacker["policy_kwargs"]["activation_fn"] is th.nn.ReLU
        assert defender["policy_kwargs"]["deterministic_action"] == "argmax"
        assert (config.frozen == {"defender"}) is frozen
        assert attacker.get("bc_policy") == (prior if "_qf" in name or "_ev" in name else None)
        assert "bc_policy" not in defender
        if "_qf" in name:
            assert attacker["bc_policy"] == "rule" and attacker["bc_weight"] == 1.0


# Q-filtered behaviour cloning in the actor loss (``bc_policy`` / ``bc_weight``, Nair et al. 2018 eq. 5).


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


def qf_trainer(attacker: dict[str, Any], seed: int = 3) -> TeamTrainer:
    specs = {
        "attacker": TeamModelSpec(MADDPG, {**TINY, **attacker}, "maddpg"),
        "defender": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
    }
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=4, seed=seed), specs, seed=seed)


def labeller_of(model: MADDPG) -> Any:
    """:return: the labeller of the model's Q-filtered cloning term (None without the term or labels)"""
    terms = [term for term in model.actor_terms if isinstance(term, QFilteredCloning)]
    return terms[0].labeller if terms else None


def test_team_run_labels_replayed_observations_with_the_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    """The trainer gives the attackers (only) the rule's actions for any batch of their observations, and a short
    run adds the term to every actor update, on the rule's labels of the sampled batch."""
    run = qf_trainer({"bc_policy": "rule", "bc_weight": 2.0})
    attacker = run.models["attacker"]
    assert isinstance(attacker, MADDPG) and labeller_of(attacker) is not None
    shape = attacker.observation_space.shape
    assert shape is not None
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(6, 2, shape[0]))).float()
    labels = labeller_of(attacker)(obs)
    expected = np.stack([rule_attacker(row) for row in obs.reshape(12, -1).numpy()]).reshape(6, 2, 5)
    np.testing.assert_allclose(labels.numpy(), expected, atol=1e-6)
    defender = run.models["defender"]
    assert isinstance(defender, MADDPG) and labeller_of(defender) is None
    calls: list[tuple[th.Tensor, float]] = []

    def spy(logits: th.Tensor, reference: th.Tensor, *rest: Any) -> tuple[th.Tensor, th.Tensor]:
        loss, share = q_filtered_bc_loss(logits, reference, *rest)
        calls.append((reference, float(share)))
        return loss, share

    monkeypatch.setattr("sb3_marl.maddpg.actor_terms.q_filtered_bc_loss", spy)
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
            label = labeller_of(model)
            if label is None or th.is_grad_enabled():
                return value  # the actor's own Q term keeps the real critic
            return value - 1e3 * (own - label(obs)).abs().sum(-1)

        critic.own_action_q = own_action_q  # type: ignore[method-assign,assignment]

    gaps = {}
    for bc in (False, True):
        run = qf_trainer({"bc_policy": "rule", "bc_weight": 50.0} if bc else {}, seed=4)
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
        qf_trainer({"bc_policy": "nope"})
    with pytest.raises(ValueError, match="bc_weight must be > 0"):
        qf_trainer({"bc_policy": "rule", "bc_weight": 0.0})
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, actor_terms=[QFilteredCloning("rule")], **TINY)
    with pytest.raises(RuntimeError, match="team trainer supplies"):
        model.learn(200)
    env.close()
