"""The hand-written gradient step (``FusedStep``) learns exactly what autograd's step learns, bit for bit."""

from __future__ import annotations

import copy
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from script_module import load_script

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.common.joint_replay_buffer import JointReplayBuffer
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.actor_terms import ActiveAgentMask, QFilteredCloning
from sb3_marl.maddpg.fused_step import FusedStep
from sb3_marl.saving import load
from sb3_marl.teams import TeamModelSpec, TeamTrainer

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"learning_starts": 128, "batch_size": 48, "train_freq": 4, "device": "cpu", "policy_kwargs": {"net_arch": [16, 8]}}


def _benchmark() -> ModuleType:
    return load_script("benchmarks/maddpg_throughput.py")


def state(model: MADDPG) -> dict[str, Any]:
    """:return: copies of everything a gradient step changes (networks, targets, optimizers)"""
    policy = model.policy
    return copy.deepcopy(
        {
            "policy": policy.state_dict(),
            "actor_optimizer": policy.actor_optimizer.state_dict(),
            "critic_optimizer": policy.critic_optimizer.state_dict(),
        }
    )


def restore(model: MADDPG, saved: dict[str, Any]) -> None:
    saved = copy.deepcopy(saved)  # an optimizer keeps the loaded state tensors and updates them in place
    model.policy.load_state_dict(saved["policy"])
    model.policy.actor_optimizer.load_state_dict(saved["actor_optimizer"])
    model.policy.critic_optimizer.load_state_dict(saved["critic_optimizer"])


def both_steps(model: MADDPG, gradient_steps: int) -> dict[str, tuple[dict[str, Any], dict[str, float]]]:
    """:return: per step (``autograd``, ``fused``): the state after ``gradient_steps`` from the same state, samples
    and random numbers, and the logged values"""
    before, out = state(model), {}
    updates = model._n_updates
    for name, train in (("autograd", model._train_autograd), ("fused", model.train)):
        restore(model, before)
        model._n_updates = updates
        np.random.seed(7)
        th.manual_seed(7)
        train(gradient_steps, model.batch_size)
        logged = {key: value for key, value in model.logger.name_to_value.items() if key.startswith("train/")}
        out[name] = (state(model), logged)
    return out


def assert_bitwise_equal(first: Any, second: Any, where: str = "") -> None:
    if isinstance(first, dict):
        assert first.keys() == second.keys(), where
        for key in first:
            assert_bitwise_equal(first[key], second[key], f"{where}/{key}")
    elif isinstance(first, list | tuple):
        assert len(first) == len(second), where
        for i, (a, b) in enumerate(zip(first, second, strict=True)):
            assert_bitwise_equal(a, b, f"{where}[{i}]")
    elif isinstance(first, th.Tensor):
        assert th.equal(first, second), f"{where}: max |diff| {(first - second).abs().max().item()}"
    else:
        assert first == second, where


def check_same_learning(model: MADDPG, gradient_steps: int = 3) -> None:
    assert model._fused_step() is not None
    before = state(model)["policy"]
    out = both_steps(model, gradient_steps)
    (slow, slow_log), (fast, fast_log) = out["autograd"], out["fused"]
    assert slow_log == fast_log and "train/critic_loss" in fast_log
    assert_bitwise_equal(slow, fast)
    assert not th.equal(fast["policy"]["critic_target.q_net.0.weight"], before["critic_target.q_net.0.weight"])


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"local_critic": True},
        {"policy_kwargs": {"net_arch": []}},
        {"policy_kwargs": {"net_arch": {"pi": [12], "qf": [16, 8]}, "activation_fn": th.nn.Tanh}},
        {"critic_warmup": 10_000},
    ],
    ids=["centralized", "local", "linear", "tanh_split", "critic_warmup"],
)
def test_fused_step_is_autograd_bit_for_bit(kwargs: dict[str, Any]) -> None:
    """Same samples and noise: the same Q values, losses and, after several steps, parameters, targets and Adam
    moments, bit for bit (the largest products are those of the 5v3 shape, 3 agents)."""
    env = make_vec_env("DefenseAttack-5v3-v0", n_envs=2, seed=0)
    kwargs = dict(kwargs)
    warmup = kwargs.pop("critic_warmup", None)
    model = MADDPG("MlpPolicy", env, seed=0, **{**SMALL, **kwargs})
    if warmup is not None:
        model.actor_learning_starts = model.learning_starts + warmup
    model.learn(512)
    check_same_learning(model)
    if warmup is not None:
        assert "train/actor_loss" not in model.logger.name_to_value


def test_fused_step_with_inactive_agents_masked() -> None:
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, actor_terms=[ActiveAgentMask()], **SMALL)  # type: ignore[arg-type]
    model.learn(512)
    model.replay_buffer.agent_active[: model.replay_buffer.pos : 2] = False  # many masked samples
    check_same_learning(model)


def test_fused_step_in_team_training_with_opponents() -> None:
    """A team critic that sees the other team, whose next actions come from the other model's target actor
    (random numbers drawn between the target's and the actor's samples)."""
    hyperparams = {key: value for key, value in SMALL.items() if key != "device"}
    spec = TeamModelSpec(MADDPG, {**hyperparams, "buffer_size": 10_000}, "maddpg")
    trainer = TeamTrainer(
        make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0), {"attacker": spec, "defender": spec}, seed=0
    )
    trainer.learn(2 * 4 * 80)
    attacker = trainer.models["attacker"]
    assert isinstance(attacker, MADDPG) and attacker.n_opponents == 2 and attacker.opponent_policy is not None
    check_same_learning(attacker)


def test_seeded_short_run_learns_the_same_parameters() -> None:
    """A seeded run with the fused step ends with the parameters of the same run with autograd's."""

    def run(autograd: bool) -> th.Tensor:
        env = make_vec_env("DefenseAttack-3v2-v0", n_envs=2, seed=3)
        model = MADDPG("MlpPolicy", env, seed=3, **{**SMALL, "train_freq": 1})  # type: ignore[arg-type]
        if autograd:
            model.train = model._train_autograd  # type: ignore[method-assign]
        model.learn(640)
        assert model._n_updates > 100
        return th.nn.utils.parameters_to_vector(model.policy.parameters()).detach()

    assert th.equal(run(autograd=False), run(autograd=True))


def test_autograd_step_where_the_fused_one_does_not_apply() -> None:
    """The cloning term and activations without a hand-written backward keep autograd's step; the workspace is
    not saved."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, **SMALL)  # type: ignore[arg-type]
    assert isinstance(model._fused_step(), FusedStep) and model._fused_step() is model._fused_step()
    built = model._fused_step()
    model.policy.actor_target = copy.deepcopy(model.policy.actor_target)  # replaced modules: a new step
    assert model._fused_step() is not built and model._fused_step().built_for(model.policy)  # type: ignore[union-attr]
    assert "_fused" in model._excluded_save_params()
    elu = MADDPG("MlpPolicy", env, seed=0, **{**SMALL, "policy_kwargs": {"net_arch": [8], "activation_fn": th.nn.ELU}})  # type: ignore[arg-type]
    assert elu._fused_step() is None
    elu.learn(256)
    assert elu._n_updates > 0
    cloning = MADDPG("MlpPolicy", env, seed=0, actor_terms=[QFilteredCloning("rule")], **SMALL)  # type: ignore[arg-type]
    assert cloning._fused_step() is None


@pytest.mark.parametrize(("memory", "track"), [(False, False), (False, True), (True, False)])
def test_block_gather_samples_what_the_per_slot_gather_sampled(memory: bool, track: bool) -> None:
    """``sample_joint`` gathers each sample's N slots as one block: the same transitions as indexing every slot."""
    box, simplex = spaces.Box(-1, 1, (7,), np.float32), spaces.Box(0, 1, (5,), np.float32)
    kwargs = {"n_envs": 12, "n_agents": 3, "optimize_memory_usage": memory, "handle_timeout_termination": not memory}
    buffer = JointReplayBuffer(40, box, simplex, device="cpu", track_active=track, **kwargs)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    for _ in range(55):  # wraps around
        obs, next_obs = rng.normal(size=(2, 12, 7)).astype(np.float32)
        infos = [{"TimeLimit.truncated": bool(rng.random() < 0.3), "agent_active": list(rng.random(3) < 0.5)}] * 12
        buffer.add(obs, next_obs, rng.random((12, 5)), rng.normal(size=12), rng.random(12) < 0.2, infos)
    np.random.seed(1)
    fast = buffer.sample_joint(64)
    np.random.seed(1)
    slow = _benchmark().per_slot_sample_joint(buffer, 64)
    assert fast.observations.shape == (64, 3, 7) and (fast.active is not None) is track
    for a, b in zip(fast, slow, strict=True):
        assert (a is None and b is None) or (a is not None and b is not None and th.equal(a, b))


def test_shipped_zip_continues_with_the_fused_step() -> None:
    """The shipped 5v3 policy (saved before the fused step, per-tensor Adam) loads and goes on learning, with the
    same parameters from either step."""
    zip_path = ROOT / "trained_agents" / "maddpg" / "DefenseAttack-5v3-v0_1" / "DefenseAttack-5v3-v0.zip"
    env_kwargs = {"event_bonus": 2.0, "time_in_obs": True, "attacker_order": "threat", "status_in_obs": True}
    env = make_vec_env("DefenseAttack-5v3-v0", n_envs=2, seed=0, env_kwargs=env_kwargs)
    model = load(zip_path, env=env, device="cpu")
    assert isinstance(model, MADDPG) and model.num_timesteps > model.learning_starts
    model.batch_size, updates = 64, model._n_updates
    model.learn(240, reset_num_timesteps=False)  # fills a buffer (not saved) and trains
    assert model._n_updates > updates
    check_same_learning(model)
