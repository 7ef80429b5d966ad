"""Seed 002's defense-and-attack game: physics, observation layout, event rules, rewards, calibration bands."""

from __future__ import annotations

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import max_cycles_test

import envs
from envs.core import ParticlePhysics, from_mpe2_continuous, from_openai_mpe, simplex_to_force, to_mpe2_continuous
from envs.core.actions import to_openai_mpe
from envs.defense_attack import DefenseAttackConfig, DefenseAttackCore, DefenseAttackEnv
from sb3_marl import make_vec_env
from sb3_marl.evaluation import evaluate_episodes, random_policy, reference_policy

RIGHT = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
STOP = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
PAPER_AC_MHR = {"2v2": 0.6786, "3v2": 0.6921, "5v3": 0.5810, "6v4": 0.4661}


def core_with(n: int, m: int, **kwargs: object) -> DefenseAttackCore:
    core = DefenseAttackCore(DefenseAttackConfig(n_attackers=n, n_defenders=m, **kwargs), n_copies=1)  # type: ignore[arg-type]
    core.reset(np.array([0]), [np.random.default_rng(0)])
    return core


# ------------------------------------------------------------------------------------------------------ physics
def test_one_hot_right_gives_plus_x_force() -> None:
    np.testing.assert_allclose(simplex_to_force(RIGHT, 5.0), [5.0, 0.0])
    np.testing.assert_allclose(simplex_to_force(np.array([1.0, 0, 0, 0, 0]), 5.0), [-5.0, 0.0])
    np.testing.assert_allclose(simplex_to_force(np.array([0, 0, 0.3, 0.7, 0]), 5.0), [0.0, -2.0])
    np.testing.assert_allclose(simplex_to_force(STOP, 5.0), [0.0, 0.0])


def test_action_converters_round_trip() -> None:
    a = np.random.default_rng(0).dirichlet(np.ones(5), size=7)
    np.testing.assert_array_equal(from_openai_mpe(to_openai_mpe(a)), a)
    np.testing.assert_array_equal(from_mpe2_continuous(to_mpe2_continuous(a)), a)
    # openai MPE [noop, +x, -x, +y, -y]: its "+x" is our "right"
    np.testing.assert_allclose(simplex_to_force(from_openai_mpe(np.array([0, 1.0, 0, 0, 0])), 1.0), [1.0, 0.0])
    # MPE2 [no_action, left, right, down, up]: its "up" is our "up"
    np.testing.assert_allclose(simplex_to_force(from_mpe2_continuous(np.array([0, 0, 0, 0, 1.0])), 1.0), [0.0, 1.0])


def test_integration_follows_the_original_mpe_order() -> None:
    physics = ParticlePhysics()
    pos, vel = np.array([[0.1, 0.2]]), np.array([[0.4, -0.2]])
    physics.integrate(pos, vel, np.array([[1.0, 2.0]]), None)
    expected_v = np.array([0.4, -0.2]) * 0.75 + np.array([1.0, 2.0]) * 0.1
    np.testing.assert_allclose(vel[0], expected_v)
    np.testing.assert_allclose(pos[0], [0.1, 0.2] + expected_v * 0.1)  # the position uses the new velocity


def test_stop_brakes_through_damping_and_speed_caps_hold() -> None:
    core = core_with(2, 2)
    for _ in range(30):  # full thrust right: the defenders reach, and never exceed, their cap
        core.step(np.tile(RIGHT, (1, 2, 1)))
        speed = np.linalg.norm(core.def_vel, axis=-1)
        assert (speed <= 1.0 + 1e-9).all()
        assert (np.linalg.norm(core.att_vel, axis=-1) <= 0.4 + 1e-9).all()
    before = np.linalg.norm(core.def_vel, axis=-1)
    core.step(np.tile(STOP, (1, 2, 1)))
    np.testing.assert_allclose(np.linalg.norm(core.def_vel, axis=-1), before * 0.75)


def test_walls_keep_bodies_in_the_field() -> None:
    core = core_with(2, 2)
    for _ in range(40):
        core.step(np.tile(RIGHT, (1, 2, 1)))
    assert np.allclose(core.def_pos[..., 0], 0.92) and (core.def_vel[..., 0] == 0).all()


# ------------------------------------------------------------------------------------------------- observations
@pytest.mark.parametrize(("n", "m", "size"), [(2, 2, 16), (3, 2, 20), (5, 3, 32), (6, 4, 40)])
def test_observation_size(n: int, m: int, size: int) -> None:
    env = DefenseAttackEnv(n_attackers=n, n_defenders=m)
    obs, _ = env.reset(seed=0)
    assert all(o.shape == (size,) for o in obs.values())
    teams = DefenseAttackEnv(n_attackers=n, n_defenders=m, attacker_policy="learned", time_in_obs=True)
    obs, _ = teams.reset(seed=0)
    assert len(obs) == n + m and all(o.shape == (size + 1,) for o in obs.values())


def test_observation_order_is_appendix_a() -> None:
    core = core_with(2, 2, attacker_policy="learned")
    core.att_pos[0] = [[0.9, 0.1], [-0.5, 0.7]]
    core.att_vel[0] = [[0.01, 0.02], [0.03, 0.04]]
    core.def_pos[0] = [[0.1, -0.2], [0.3, 0.0]]
    core.def_vel[0] = [[0.05, 0.06], [0.07, 0.08]]
    obs = core.observations()[0]
    a0, a1, d0, d1 = core.att_pos[0, 0], core.att_pos[0, 1], core.def_pos[0, 0], core.def_pos[0, 1]
    va1, vd0, vd1, va0 = core.att_vel[0, 1], core.def_vel[0, 0], core.def_vel[0, 1], core.att_vel[0, 0]
    attacker_0 = np.concatenate([a0, va0, a0 - a1, va1, a0 - d0, vd0, a0 - d1, vd1])
    defender_1 = np.concatenate([d1, vd1, d1 - a0, va0, d1 - a1, va1, d1 - d0, vd0])
    np.testing.assert_allclose(obs[0], attacker_0, atol=1e-6)
    np.testing.assert_allclose(obs[3], defender_1, atol=1e-6)


def test_threat_order_and_status_flags() -> None:
    core = core_with(3, 2, attacker_order="threat", status_in_obs=True, time_in_obs=True)
    core.att_pos[0] = [[0.9, 0.0], [0.0, 0.5], [-0.7, 0.0]]  # distances to the zone 0.9, 0.5, 0.7
    core.stopped[0] = [False, True, False]  # the nearest one is already captured: it sorts last
    core.def_pos[0] = [[0.1, 0.1], [-0.1, 0.0]]
    obs = core.observations()[0]
    assert obs.shape == (2, 4 * 5 + 3 + 1) and core.config.obs_dim == 24
    for j in range(2):
        listed = core.def_pos[0, j] - obs[j, 4:16].reshape(3, 4)[:, :2]
        np.testing.assert_allclose(listed, core.att_pos[0, [2, 0, 1]], atol=1e-6)  # active by distance, stopped last
        np.testing.assert_array_equal(obs[j, 20:23], [1.0, 1.0, 0.0])
        assert obs[j, 16:20].tolist() == pytest.approx([*(core.def_pos[0, j] - core.def_pos[0, 1 - j]).tolist(), 0, 0])
    # index order (the default): the flags follow the attackers' indices
    plain = core_with(3, 2, status_in_obs=True, time_in_obs=True)
    for array in ("att_pos", "def_pos", "stopped"):
        getattr(plain, array)[0] = getattr(core, array)[0]
    np.testing.assert_allclose(plain.observations()[0][:, 20:23], [[1.0, 0.0, 1.0]] * 2)


# -------------------------------------------------------------------------------------------------- event rules
def test_hit_is_checked_before_capture() -> None:
    core = core_with(1, 1)
    core.att_pos[0, 0] = [0.2, 0.0]  # one rule step (0.04) brings it to 0.16 <= 0.18
    core.def_pos[0, 0] = [0.16, 0.0]  # and a defender sits within the capture distance
    core.step(np.tile(STOP, (1, 1, 1)))
    assert core.hit[0, 0] and not core.captured[0, 0]
    assert core.metrics(np.array([0]))[0]["MHR"] == 1.0 and core.metrics(np.array([0]))[0]["captures"] == 0


def test_no_double_capture_and_stopped_attackers_freeze() -> None:
    core = core_with(2, 1)
    core.att_pos[0] = [[0.6, 0.0], [-0.95, 0.0]]
    core.def_pos[0, 0] = [0.52, 0.0]
    core.step(np.tile(STOP, (1, 1, 1)))
    assert core.captured[0, 0] and core.stopped[0, 0]
    frozen = core.att_pos[0, 0].copy()
    obs_before = core.observations()[0, 0, 4:6].copy()
    for _ in range(5):
        rewards, _, _ = core.step(np.tile(STOP, (1, 1, 1)))
    assert core.captures_by[0, 0] == 1 and core.metrics(np.array([0]))[0]["captures"] == 1
    np.testing.assert_array_equal(core.att_pos[0, 0], frozen)
    assert (core.att_vel[0, 0] == 0).all()
    # still observed where it stopped (the defender did not move either) and still in eq. (8)
    np.testing.assert_allclose(core.observations()[0, 0, 4:6], obs_before, atol=1e-6)
    team = np.linalg.norm(core.att_pos[0], axis=-1).sum()
    nearest_active = np.linalg.norm(core.def_pos[0, 0] - core.att_pos[0, 1])  # B8: the active one
    np.testing.assert_allclose(rewards[0, 0], 0.5 * team - 0.5 * nearest_active, rtol=1e-6)


def test_nearest_over_all_uses_the_frozen_attacker() -> None:
    core = core_with(2, 1, nearest_over="all")
    core.att_pos[0] = [[0.6, 0.0], [-0.95, 0.0]]
    core.def_pos[0, 0] = [0.52, 0.0]
    core.step(np.tile(STOP, (1, 1, 1)))
    rewards, _, _ = core.step(np.tile(STOP, (1, 1, 1)))
    team = np.linalg.norm(core.att_pos[0], axis=-1).sum()
    nearest = np.linalg.norm(core.def_pos[0, 0] - core.att_pos[0, 0])
    np.testing.assert_allclose(rewards[0, 0], 0.5 * team - 0.5 * nearest, rtol=1e-6)


def test_event_bonus_and_termination_when_all_stopped() -> None:
    core = core_with(1, 1, event_bonus=2.0, terminate_when_all_stopped=True)
    core.att_pos[0, 0] = [0.6, 0.0]
    core.def_pos[0, 0] = [0.52, 0.0]
    rewards, terminated, truncated = core.step(np.tile(STOP, (1, 1, 1)))
    team = np.linalg.norm(core.att_pos[0], axis=-1).sum()
    own = np.linalg.norm(core.def_pos[0, 0] - core.att_pos[0, 0])
    np.testing.assert_allclose(rewards[0, 0], 0.5 * team - 0.5 * own + 2.0, rtol=1e-6)
    assert terminated[0] and not truncated[0]


def test_attacker_event_bonus_rewards_a_hit_and_penalizes_a_capture_outside_mar() -> None:
    core = core_with(2, 1, attacker_policy="learned", attacker_event_bonus=1.5)
    plain = core_with(2, 1, attacker_policy="learned")
    for c in (core, plain):
        c.att_pos[0] = [[0.05, 0.0], [0.6, 0.0]]  # attacker 0 inside the zone, attacker 1 next to the defender
        c.att_vel[0] = 0.0
        c.def_pos[0, 0] = [0.52, 0.0]
    rewards, _, _ = core.step(np.tile(STOP, (1, 3, 1)))
    base, _, _ = plain.step(np.tile(STOP, (1, 3, 1)))
    assert core.hit[0, 0] and core.captured[0, 1]
    np.testing.assert_allclose(rewards[0, :2], base[0, :2] + [1.5, -1.5], rtol=1e-6)
    np.testing.assert_allclose(rewards[0, 2], base[0, 2])  # the defender's reward is unchanged
    np.testing.assert_allclose(core.sum_attackers, plain.sum_attackers)  # MAR keeps eq. (6)
    later, _, _ = core.step(np.tile(STOP, (1, 3, 1)))  # stopped attackers: no second bonus
    np.testing.assert_allclose(later[0, :2], -np.linalg.norm(core.att_pos[0], axis=-1), rtol=1e-6)


def test_attacker_shaping_is_potential_based_progress_outside_mar() -> None:
    """With ``attacker_shaping_gamma = g`` the attackers' step reward is their progress ``(|p| - |p'|) / (1 - g)``, and
    the discounted sum over an episode is eq. (6)'s plus ``g^T Phi(s_T) - Phi(s_0)`` (``Phi = -|p| / (1 - g)``): the
    telescoping sum of potential-based shaping. Defenders' rewards and MAR keep the paper's reward."""
    g = 0.95
    shaped = core_with(3, 2, attacker_policy="learned", attacker_shaping_gamma=g)
    plain = core_with(3, 2, attacker_policy="learned")
    rng = np.random.default_rng(4)
    start = np.linalg.norm(shaped.att_pos[0], axis=-1)
    sums, plain_sums = np.zeros(3), np.zeros(3)
    for t in range(40):
        actions = rng.dirichlet(np.ones(5), size=(1, 5))
        before = np.linalg.norm(shaped.att_pos[0], axis=-1)
        rewards, _, _ = shaped.step(actions)
        base, _, _ = plain.step(actions)
        after = np.linalg.norm(shaped.att_pos[0], axis=-1)
        np.testing.assert_allclose(rewards[0, :3], (before - after) / (1 - g), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(rewards[0, 3:], base[0, 3:])
        sums += g**t * rewards[0, :3]
        plain_sums += g**t * base[0, :3]
    end = np.linalg.norm(shaped.att_pos[0], axis=-1)
    np.testing.assert_allclose(sums, plain_sums + g**40 * (-end / (1 - g)) + start / (1 - g), rtol=1e-4)
    np.testing.assert_allclose(shaped.sum_attackers, plain.sum_attackers)  # MAR keeps eq. (6)
    with pytest.raises(ValueError, match=r"attacker_shaping_gamma must be in \[0, 1\)"):
        DefenseAttackConfig(attacker_shaping_gamma=1.0)


def test_discrete_actions_are_one_hot_simplex_actions() -> None:
    a = core_with(2, 2, action_type="discrete")
    b = core_with(2, 2)
    a.step(np.array([[1, 4]]))
    b.step(np.array([[RIGHT, STOP]]))
    np.testing.assert_array_equal(a.observations(), b.observations())


def test_mar_over_both_teams_is_not_positive_with_lambda_half_and_two_defenders() -> None:
    """SPEC 4.5: with lambda M = 1 the team terms cancel the attackers' eq. (6), leaving (1 - lambda) sum r_bar <= 0."""
    env = make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=20, seed=0)
    result = evaluate_episodes(random_policy(env), env, n_eval_episodes=20)
    assert all(m["MAR"] <= 1e-9 for m in result.metrics)
    assert all(abs(m["MAR"] - m["MAR_defenders"] - m["MAR_attackers"]) < 1e-6 for m in result.metrics)


# ------------------------------------------------------------------------------------------------ the PettingZoo env
def test_max_cycles_truncates() -> None:
    import envs.defense_attack_v0 as module

    max_cycles_test(module)


def test_metrics_at_episode_end() -> None:
    env = pettingzoo.make("parallel", "DefenseAttack-3v2-v0")
    env.reset(seed=3)
    for _ in range(40):
        _, _, _, truncs, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert all(truncs.values())
    metrics = infos["defender_0"]["metrics"]
    assert {"MHR", "MSR", "MAR", "MAR_defenders", "MAR_attackers", "capture_steps"} <= set(metrics)
    assert 0.0 <= metrics["MHR"] <= 1.0 and metrics["MSR"] in (0.0, 1.0)
    assert metrics["hits"] == infos["defender_0"]["H"]


def test_registered_ids() -> None:
    ids = envs.defense_attack_ids()
    assert len(ids) == 8
    env = pettingzoo.make("parallel", "DefenseAttackTeams-6v4-v0")
    assert env.possible_agents == [f"attacker_{i}" for i in range(6)] + [f"defender_{j}" for j in range(4)]


# --------------------------------------------------------------------------------------- calibration (SPEC 4.5)
@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["2v2", "3v2", "5v3", "6v4"])
def test_calibration_random_and_greedy_defenders(scenario: str) -> None:
    env = make_vec_env(f"DefenseAttack-{scenario}-v0", n_envs=100, seed=0)
    env.action_space.seed(0)
    random_mhr = evaluate_episodes(random_policy(env), env, n_eval_episodes=1000).summary()["MHR"]
    assert abs(random_mhr - PAPER_AC_MHR[scenario]) <= 0.05, random_mhr
    greedy_mhr = evaluate_episodes(reference_policy(env, "greedy"), env, n_eval_episodes=1000, seed=1).summary()["MHR"]
    assert greedy_mhr < 0.01, greedy_mhr
