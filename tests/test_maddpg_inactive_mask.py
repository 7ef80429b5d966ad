"""``mask_inactive_agents``: agents the env reports inactive (captured or hit attackers) stay out of the actor loss."""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces

from envs.defense_attack import DefenseAttackConfig, DefenseAttackCore
from sb3_marl import make_vec_env
from sb3_marl.common.joint_replay_buffer import JointReplayBuffer
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.actor_terms import ActiveAgentMask

STOP = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
SMALL = {"learning_starts": 64, "batch_size": 32, "train_freq": 4, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}


def test_defense_env_reports_which_agents_are_active() -> None:
    """A captured attacker's flag drops; the free attacker and the defender stay active."""
    core = DefenseAttackCore(DefenseAttackConfig(n_attackers=2, n_defenders=1, attacker_policy="learned"), n_copies=1)
    core.reset(np.array([0]), [np.random.default_rng(0)])
    assert core.copy_infos()[0]["agent_active"] == [True, True, True]
    core.att_pos[0] = [[-0.8, 0.0], [0.6, 0.0]]
    core.att_vel[0] = 0.0
    core.def_pos[0, 0] = [0.52, 0.0]
    core.step(np.tile(STOP, (1, 3, 1)))
    assert core.captured[0, 1] and core.copy_infos()[0]["agent_active"] == [True, False, True]
    rule = DefenseAttackCore(DefenseAttackConfig(n_attackers=2, n_defenders=2), n_copies=1)
    rule.reset(np.array([0]), [np.random.default_rng(0)])
    assert rule.copy_infos()[0]["agent_active"] == [True, True]  # rule attackers are not agents


def test_buffer_stores_the_flags_before_each_step() -> None:
    """The step where an agent is captured still counts (its action moved it); the following ones do not; a new
    episode starts all active. Untracked buffers keep no flags."""
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    buffer = JointReplayBuffer(16, box, box, device="cpu", n_envs=2, n_agents=2, track_active=True)
    obs, act = np.zeros((2, 2), np.float32), np.zeros((2, 2), np.float32)
    steps = [([True, False], False), ([True, False], False), ([False, False], True), ([True, True], False)]
    for flags, done in steps:
        infos = [{"agent_active": flags}, {}]
        buffer.add(obs, obs, act, np.zeros(2), np.array([done, done]), infos)
    np.testing.assert_array_equal(buffer.agent_active[:4, 0], [[True, True], [True, False], [True, False], [True, True]])
    assert buffer.sample_joint(8).active is not None
    plain = JointReplayBuffer(16, box, box, device="cpu", n_envs=2, n_agents=2)
    plain.add(obs, obs, act, np.zeros(2), np.zeros(2, dtype=bool), [{}, {}])
    assert not hasattr(plain, "agent_active") and plain.sample_joint(4).active is None


def test_inactive_samples_do_not_move_the_actor() -> None:
    """With every stored agent inactive the actor's gradient is zero (the critic still learns); with them active it is
    not. Without the option the buffer keeps no flags."""
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, actor_terms=[ActiveAgentMask()], **SMALL)  # type: ignore[arg-type]
    model.learn(512)
    assert model.replay_buffer.track_active

    def after_train(active: bool) -> tuple[bool, bool]:
        model.replay_buffer.agent_active[:] = active
        critic0 = th.nn.utils.parameters_to_vector(model.policy.critic.parameters()).detach().clone()
        model.train(gradient_steps=3, batch_size=32)  # the grads left are those of the last step
        grads = [p.grad for p in model.policy.actor.parameters()]
        actor_grad = any(g is not None and bool(g.abs().max() > 0) for g in grads)
        critic = th.nn.utils.parameters_to_vector(model.policy.critic.parameters())
        return actor_grad, not th.equal(critic, critic0)

    assert after_train(active=False) == (False, True)
    assert after_train(active=True) == (True, True)
    plain = MADDPG("MlpPolicy", make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0), seed=0, **SMALL)  # type: ignore[arg-type]
    plain.learn(256)
    assert not plain.replay_buffer.track_active


def test_team_view_gives_each_team_its_own_flags() -> None:
    """In team training the attackers' buffer holds the attackers' flags (some drop as they are captured or hit)
    and the defenders', which never stop, stay active."""
    from sb3_marl.teams import TeamModelSpec, TeamTrainer

    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=4, seed=2)
    small = {k: v for k, v in SMALL.items() if k != "device"}
    specs = {
        team: TeamModelSpec(MADDPG, {**small, "mask_inactive_agents": True}, "maddpg") for team in ("attacker", "defender")
    }
    trainer = TeamTrainer(env, specs, seed=2).learn(4000)
    models = [trainer.models[team] for team in ("attacker", "defender")]
    assert all(isinstance(model, MADDPG) for model in models)
    attackers, defenders = (model.replay_buffer for model in models if isinstance(model, MADDPG))
    filled = attackers.pos
    assert attackers.agent_active.shape[1:] == (4, 2) and not attackers.agent_active[:filled].all()
    assert defenders.agent_active[:filled].all()
    trainer.close()
