"""The centralized critic's factorized first layer computes MADDPG eq. 22 exactly as the literal evaluation does."""

from __future__ import annotations

from types import ModuleType

import pytest
import torch as th
from script_module import load_script
from torch import nn

from sb3_marl.maddpg.policies import MADDPGCritic


def _benchmark() -> ModuleType:
    return load_script("benchmarks/maddpg_throughput.py")


@pytest.mark.parametrize(("n_agents", "n_opponents", "net_arch"), [(3, 0, [64, 64]), (4, 2, [32]), (2, 3, [])])
def test_factorized_critic_equals_literal_eq22(n_agents: int, n_opponents: int, net_arch: list[int]) -> None:
    literal = _benchmark()
    th.manual_seed(0)
    obs_dim, action_dim, batch = 7, 5, 33
    critic = MADDPGCritic(obs_dim, action_dim, n_agents, net_arch, nn.ReLU, local=False, n_opponents=n_opponents)
    obs, actions = th.randn(batch, n_agents, obs_dim), th.rand(batch, n_agents, action_dim)
    own = th.rand(batch, n_agents, action_dim)
    opp = (th.randn(batch, n_opponents, obs_dim), th.rand(batch, n_opponents, action_dim)) if n_opponents else (None, None)

    q_fast, q_slow = critic(obs, actions, *opp), literal.literal_q(critic, obs, actions, *opp)
    assert q_fast.shape == (batch, n_agents)
    th.testing.assert_close(q_fast, q_slow, rtol=1e-5, atol=1e-5)
    own_fast = critic.own_action_q(obs, actions, own, *opp)
    own_slow = literal.literal_own_action_q(critic, obs, actions, own, *opp)
    th.testing.assert_close(own_fast, own_slow, rtol=1e-5, atol=1e-5)
    # own action = buffer action gives the plain Q values
    th.testing.assert_close(critic.own_action_q(obs, actions, actions, *opp), q_slow, rtol=1e-5, atol=1e-5)

    # the gradients (critic weights and the actor's action input) are the same too
    own.requires_grad_(True)
    critic.own_action_q(obs, actions, own, *opp).sum().backward()
    fast_grads = [p.grad.clone() for p in critic.parameters() if p.grad is not None]
    assert own.grad is not None
    fast_grads.append(own.grad.clone())
    critic.zero_grad()
    own.grad = None
    literal.literal_own_action_q(critic, obs, actions, own, *opp).sum().backward()
    slow_grads = [p.grad for p in critic.parameters() if p.grad is not None] + [own.grad]
    assert len(fast_grads) == len(slow_grads)
    for fast, slow in zip(fast_grads, slow_grads, strict=True):
        th.testing.assert_close(fast, slow, rtol=1e-4, atol=1e-5)


def test_benchmark_reports_each_learner_and_the_ratios() -> None:
    argv = ["--rounds", "1", "--gradient-steps", "2", "--steps", "96", "--fill", "0.02", "--learner-threads", "1", "2"]
    result = _benchmark().main([*argv, "--paths", "issue", "autograd", "current"])
    assert result["baseline"] == "issue_1t" and result["agent_steps_per_update"] == 48
    assert result["buffer_rows"] >= int(0.02 * 1_000_000 / 48)
    for part in ("learner", "learner_cpu", "training", "training_cpu"):
        rows = result[part]
        assert set(rows) == {"issue_1t", "autograd_1t", "current_1t", "current_1t_lt2"}
        for row in rows.values():
            assert row["median"] > 0 and len(row["rounds"]) == 1
            assert abs(row["ratio"] - row["rounds"][0] / rows["issue_1t"]["rounds"][0]) < 1e-9
