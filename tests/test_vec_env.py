"""VecEnv contract (RELIABILITY E5-E9) and a regression test for each SuperSuit defect the adapter fixes."""

from __future__ import annotations

import csv
import functools
import time
from pathlib import Path

import numpy as np
import pytest
import supersuit as ss
from mpe2 import simple_spread_v3
from sb3_contrib import MaskablePPO
from stable_baselines3 import PPO
from toy_envs import ToyEnv

from sb3_marl import AgentLayout, make_vec_env
from sb3_marl.vec_env import AgentDeathError, ClosedVecEnvError, IncompatibleAgentSpaces, NonFiniteValueError, SuperSuitVecEnv

SPREAD = "mpe2/simple_spread_v3"


def _random_actions(venv, rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, venv.action_space.n, size=venv.num_envs)


def _run(venv, steps: int, seed: int = 0) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        out.append(venv.step(_random_actions(venv, rng)))
    return out


# --------------------------------------------------------------------------------------------- E5 shapes, dones
def test_shapes_layout_and_bool_dones() -> None:
    venv = make_vec_env(SPREAD, n_envs=3, seed=0, env_kwargs={"N": 2, "max_cycles": 4})
    assert venv.num_envs == 6
    assert venv.layout == AgentLayout(3, ("agent_0", "agent_1"), ("agent", "agent"), (True, True))
    obs = venv.reset()
    assert obs.shape == (6, 12)  # N=2: velocity, position, landmarks, the other agent, communication
    assert len(venv.reset_infos) == 6
    for _, rewards, dones, infos in _run(venv, 8):
        assert dones.dtype == np.bool_  # SuperSuit returns uint8
        assert rewards.shape == (6,) and len(infos) == 6
    venv.close()


def test_stock_supersuit_defects_still_exist() -> None:
    """The reasons the adapter exists: if these start passing upstream, the adapter's fixes can be revisited."""
    stock = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(simple_spread_v3.parallel_env(max_cycles=2)), 2, 0, "stable_baselines3"
    )
    with pytest.raises(AttributeError, match="seed"):
        PPO("MlpPolicy", stock, seed=0, device="cpu")
    stock.reset()
    _, _, dones, infos = stock.step(np.zeros(stock.num_envs, dtype=int))
    _, _, dones, infos = stock.step(np.zeros(stock.num_envs, dtype=int))
    assert dones.all() and not any("TimeLimit.truncated" in info for info in infos)
    stock.close()


def test_truncation_vs_termination_flags() -> None:
    """TimeLimit.truncated == truncated and not terminated, on every done slot; terminal_observation present."""
    trunc_env = make_vec_env(lambda: ToyEnv(max_cycles=3), n_envs=2, seed=0)
    term_env = make_vec_env(lambda: ToyEnv(max_cycles=3, terminate_at=3), n_envs=2, seed=0)
    for venv, expected in ((trunc_env, True), (term_env, False)):
        venv.reset()
        steps = _run(venv, 3)
        for _, _, dones, _ in steps[:2]:
            assert not dones.any()
        obs, _, dones, infos = steps[2]
        assert dones.all()
        for i, info in enumerate(infos):
            assert info["TimeLimit.truncated"] is expected
            assert info["terminal_observation"][0] == 3  # the step counter of the last observation
            assert obs[i][0] == 0  # auto-reset: the returned observation starts the next episode
        venv.close()


def test_ppo_bootstraps_at_timeouts() -> None:
    """SB3 adds gamma * V(terminal_obs) to the reward only on slots marked TimeLimit.truncated."""
    venv = make_vec_env(lambda: ToyEnv(max_cycles=4), n_envs=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, gamma=0.9, seed=0, device="cpu")
    model.learn(16)
    rewards = model.rollout_buffer.rewards
    # Steps 4 and 8 of each slot end by time-out: reward 1 + 0.9 * V(terminal obs) != 1; other steps stay 1.
    done_rows = [3, 7]
    other = np.delete(rewards, done_rows, axis=0)
    assert np.allclose(other, 1.0)
    assert not np.allclose(rewards[done_rows], 1.0)
    venv.close()


def test_dqn_stores_timeouts_in_replay_buffer() -> None:
    from stable_baselines3 import DQN

    venv = make_vec_env(SPREAD, n_envs=2, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    model = DQN("MlpPolicy", venv, learning_starts=1000, buffer_size=1000, seed=0, device="cpu")
    model.learn(200)
    buffer = model.replay_buffer
    assert buffer is not None
    size = buffer.pos if not buffer.full else buffer.buffer_size
    assert buffer.timeouts[:size].sum() > 0
    np.testing.assert_array_equal(buffer.timeouts[:size], buffer.dones[:size])  # every MPE episode end is a time-out
    venv.close()


# ------------------------------------------------------------------------------------------------- E6 seeding
def test_seed_works_with_every_sb3_constructor() -> None:
    venv = make_vec_env(SPREAD, n_envs=2, env_kwargs={"max_cycles": 5})
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=0, device="cpu")
    model.learn(96)
    venv.close()


def test_same_seed_same_obs_and_distinct_copies() -> None:
    a = make_vec_env(SPREAD, n_envs=3, seed=3)
    b = make_vec_env(SPREAD, n_envs=3, seed=3)
    c = make_vec_env(SPREAD, n_envs=3, seed=4)
    obs_a, obs_b, obs_c = a.reset(), b.reset(), c.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a, obs_c)
    per_copy = a.layout.reshape(obs_a)
    assert not np.array_equal(per_copy[0], per_copy[1]) and not np.array_equal(per_copy[1], per_copy[2])
    # seed() is applied at the next reset only, with copy k getting seed + k
    assert a.seed(7)[:3] == [7, 7, 7] and a.seed(7)[3] == 8
    np.testing.assert_array_equal(a.reset(), make_vec_env(SPREAD, n_envs=3, seed=7).reset())
    assert not np.array_equal(a.reset(), make_vec_env(SPREAD, n_envs=3, seed=7).reset())  # unseeded reset moves on
    for venv in (a, b, c):
        venv.close()


def test_distinct_copy_seeds_with_worker_processes() -> None:
    """SuperSuit gives copies duplicate seeds with num_cpus >= 2; here copy k gets seed + k in any process."""
    local = make_vec_env(SPREAD, n_envs=4, seed=11)
    procs = make_vec_env(SPREAD, n_envs=4, seed=11, num_cpus=2)
    obs_local, obs_procs = local.reset(), procs.reset()
    np.testing.assert_array_equal(obs_local, obs_procs)
    copies = procs.layout.reshape(obs_procs)
    assert len({copies[k].tobytes() for k in range(4)}) == 4
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = _random_actions(local, rng)
        step_local, step_procs = local.step(actions), procs.step(actions)
        np.testing.assert_array_equal(step_local[0], step_procs[0])
        np.testing.assert_array_equal(step_local[1], step_procs[1])
    local.close()
    procs.close()


def test_same_seed_gives_identical_parameters() -> None:
    def train(seed: int) -> np.ndarray:
        venv = make_vec_env(SPREAD, n_envs=2, env_kwargs={"max_cycles": 10})
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=seed, device="cpu", policy_kwargs={"net_arch": [16]})
        model.learn(192)
        venv.close()
        return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])

    first, again, other = train(1), train(1), train(2)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


# ------------------------------------------------------------------------------------- E7 heterogeneous spaces
def test_heterogeneous_spaces_are_rejected_with_a_fix() -> None:
    with pytest.raises(IncompatibleAgentSpaces) as err:
        make_vec_env("mpe2/simple_adversary_v3")
    message = str(err.value)
    assert "adversary_0: Box" in message and "(8,)" in message and "(10,)" in message
    assert "pad_observations" in message and "agent_indicator" in message


def test_padding_and_agent_indicator() -> None:
    venv = make_vec_env(
        lambda: ToyEnv(n_agents=3, obs_sizes=[2, 4, 3]), n_envs=2, seed=0, pad_observations=True, agent_indicator="id"
    )
    obs = venv.reset()
    assert venv.observation_space.shape == (4 + 3,)
    per_copy = venv.layout.reshape(obs)
    np.testing.assert_array_equal(per_copy[:, :, 4:], np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert (per_copy[:, 0, 2:4] == 0).all() and (per_copy[:, 2, 3] == 0).all()  # zero padding
    assert (per_copy[:, 1, 1:4] != 0).all()
    venv.close()
    tag = make_vec_env("mpe2/simple_tag_v3", n_envs=2, seed=0, pad_observations=True, agent_indicator="type")
    obs = tag.reset()
    teams = np.array(tag.layout.teams * 2)
    assert (obs[teams == "adversary", -2:] == [1, 0]).all() and (obs[teams == "agent", -2:] == [0, 1]).all()
    tag.close()


# ----------------------------------------------------------------------------------------------- E8 agent death
def test_agent_death_error_suggests_mask() -> None:
    venv = make_vec_env(lambda: ToyEnv(n_agents=3, max_cycles=6, leave_at={"agent_1": 2}), n_envs=1, seed=0)
    venv.reset()
    with pytest.raises(AgentDeathError, match="agent_death='mask'"):
        _run(venv, 3)
    venv.close()


def test_agent_death_mask_reports_departure_once_and_no_extra_step() -> None:
    envs: list[ToyEnv] = []

    def factory() -> ToyEnv:
        envs.append(ToyEnv(n_agents=3, max_cycles=6, leave_at={"agent_1": 2}))
        return envs[-1]

    venv = make_vec_env(factory, n_envs=1, seed=0, agent_death="mask")
    toy = envs[-1]
    venv.reset()
    rng = np.random.default_rng(0)
    steps, alive = [], []
    for _ in range(6):
        steps.append(venv.step(_random_actions(venv, rng)))
        alive.append(venv.alive_mask.tolist())
    obs, rewards, dones, infos = steps[1]  # step 2: agent_1 leaves
    assert dones.tolist() == [False, True, False]
    assert infos[1]["TimeLimit.truncated"] is False and infos[1]["alive"] is False
    assert infos[1]["terminal_observation"][0] == 2  # its real last observation
    assert rewards[1] == 1.0 and (obs[1] == 0).all()
    assert alive[0] == [True, True, True] and alive[1:5] == [[True, False, True]] * 4
    for obs, rewards, dones, infos in steps[2:5]:  # dead: zero obs, zero reward, not done, never stepped
        assert rewards[1] == 0.0 and (obs[1] == 0).all() and not dones[1] and infos[1]["alive"] is False
    assert all("agent_1" not in a for a in toy.actions_seen[2:])
    _, _, dones, infos = steps[5]
    assert dones.all()
    episode = infos[0]["episode"]
    assert episode["l"] == 6 and toy.steps_taken == 6  # the env was stepped exactly as long as its episode
    assert episode["r_agents"] == [6.0, 2.0, 6.0]
    assert alive[5] == [True, True, True]  # new episode, everyone back
    venv.close()


def test_agent_death_mask_trains() -> None:
    venv = make_vec_env(
        lambda: ToyEnv(n_agents=3, max_cycles=6, leave_at={"agent_1": 2}), n_envs=2, seed=0, agent_death="mask"
    )
    PPO("MlpPolicy", venv, n_steps=16, batch_size=48, seed=0, device="cpu").learn(96)
    venv.close()


# ---------------------------------------------------------------------------------------------- E9 NaN / inf
def test_check_nan_names_copy_agent_and_step() -> None:
    venv = make_vec_env(lambda: ToyEnv(n_agents=2, max_cycles=10, nan_at=3), n_envs=2, seed=0, check_nan=True)
    venv.reset()
    with pytest.raises(NonFiniteValueError, match=r"NaN in rewards of copy 0 / agent 'agent_1' \(slot 1\) at step 3"):
        _run(venv, 5)
    venv.close()


def test_check_nan_on_actions() -> None:
    venv = make_vec_env(SPREAD, n_envs=2, seed=0, env_kwargs={"continuous_actions": True}, check_nan=True)
    venv.reset()
    actions = np.zeros((venv.num_envs, 5), dtype=np.float32)
    actions[4, 2] = np.inf
    with pytest.raises(NonFiniteValueError, match="inf in actions of copy 1 / agent 'agent_1'"):
        venv.step(actions)
    venv.close()


# --------------------------------------------------------------------------------------- episode statistics
def test_episode_statistics_are_per_copy(tmp_path: Path) -> None:
    venv = make_vec_env(SPREAD, n_envs=2, seed=0, env_kwargs={"N": 3, "max_cycles": 5}, monitor_dir=str(tmp_path))
    venv.reset()
    episodes = [(i, info["episode"]) for _, _, _, infos in _run(venv, 15) for i, info in enumerate(infos) if "episode" in info]
    assert [i for i, _ in episodes] == [0, 3] * 3  # first slot of each copy, 3 episodes of 5 steps each
    assert venv.episode_counts.tolist() == [3, 3]
    first = episodes[0][1]
    assert first["l"] == 5 and len(first["r_agents"]) == 3
    assert first["r"] == pytest.approx(np.mean(first["r_agents"]), abs=1e-5)
    venv.close()
    with open(tmp_path / "monitor.csv") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    # The monitor's l counts agent-steps (3 agents x 5 steps), as num_timesteps does; steps is the copy's own.
    assert len(rows) == 6 and all(row["l"] == "15" and row["steps"] == "5" for row in rows)


# ------------------------------------------------------------------------------------------- masks, close
def test_action_masks_reach_maskable_ppo() -> None:
    venv = make_vec_env(lambda: ToyEnv(n_agents=2, max_cycles=5, masked_action=1), n_envs=2, seed=0)
    venv.reset()
    masks = venv.env_method("action_masks")
    assert len(masks) == 4 and all(m.tolist() == [True, False, True] for m in masks)
    model = MaskablePPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=0, device="cpu")
    model.learn(128)
    assert (model.rollout_buffer.actions != 1).all()
    venv.close()


def test_close_is_fast_idempotent_and_final() -> None:
    venv = make_vec_env(SPREAD, n_envs=4, seed=0, num_cpus=2)
    venv.reset()
    assert isinstance(venv, SuperSuitVecEnv)
    procs = list(venv.venv.procs)
    start = time.monotonic()
    venv.close()
    venv.close()
    assert time.monotonic() - start < 3.0  # SuperSuit's own close waits 10 s per worker
    assert not any(p.is_alive() for p in procs)
    with pytest.raises(ClosedVecEnvError):
        venv.reset()


def test_registered_id_and_factory_give_the_same_env() -> None:
    by_id = make_vec_env(SPREAD, n_envs=2, seed=5, env_kwargs={"N": 2})
    by_factory = make_vec_env(functools.partial(simple_spread_v3.parallel_env, N=2), n_envs=2, seed=5)
    np.testing.assert_array_equal(by_id.reset(), by_factory.reset())
    by_id.close()
    by_factory.close()
