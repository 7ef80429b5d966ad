"""MAPPO in team training (SPEC B12): its centralized critic sees both teams, its actor only its own observation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from team_interrupts import InterruptAfterCheckpoint, Interrupted

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.mappo import MAPPO, JointObservationWrapper
from sb3_marl.saving import load, read_metadata
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.team_checkpoints import TeamCheckpointer, resume_teams

ENV_ID = "DefenseAttackTeams-2v2-v0"
N_STEPS = 48  # > max_steps = 40: every rollout crosses an episode end (truncation) and the reset that follows
MAPPO_TINY = {"n_steps": N_STEPS, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
PPO_TINY = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
MADDPG_TINY = {
    "learning_starts": 64,
    "batch_size": 32,
    "train_freq": 5,
    "buffer_size": 10_000,
    "policy_kwargs": {"net_arch": [16]},
}


def trainer_for(attacker: TeamModelSpec, defender: TeamModelSpec, seed: int = 0) -> TeamTrainer:
    return TeamTrainer(make_vec_env(ENV_ID, n_envs=2, seed=seed), {"attacker": attacker, "defender": defender}, seed=seed)


def mappo_vs_ppo(**extra: Any) -> TeamTrainer:
    return trainer_for(TeamModelSpec(MAPPO, {**MAPPO_TINY, **extra}, "mappo"), TeamModelSpec(PPO, PPO_TINY, "ppo"))


def blocks(model: MAPPO) -> tuple[slice, slice, slice]:
    """:return: the columns of the own observation, the own team's joint block and the opponents' block of a row"""
    d, n, k = model.policy.own_dim, model.n_agents, model.n_opponents
    return slice(0, d), slice(d, d + n * d), slice(d + n * d, d + (n + k) * d)


def test_team_critic_input_width() -> None:
    """(a) On a team view the critic reads (N + K) d + N inputs; critic_sees_opponents=False keeps N d + N."""
    trainer = mappo_vs_ppo()
    model = trainer.models["attacker"]
    assert isinstance(model, MAPPO)
    d = model.policy.own_dim
    assert trainer.views["attacker"].n_opponents == 2 and model.n_opponents == 2
    assert model.policy.critic_observation_space.shape == ((2 + 2) * d + 2,)
    assert model.policy.rollout_dim == d + (2 + 2) * d + 2 == model.rollout_buffer.obs_shape[0]
    first_vf_layer = next(m for m in model.policy.mlp_extractor.value_net if isinstance(m, th.nn.Linear))
    assert first_vf_layer.in_features == (2 + 2) * d + 2
    own_only = mappo_vs_ppo(critic_sees_opponents=False)
    old = own_only.models["attacker"]
    assert isinstance(old, MAPPO) and old.n_opponents == 0
    assert old.policy.critic_observation_space.shape == (2 * d + 2,)
    own_only.learn(2 * 4 * N_STEPS)  # the old behaviour still trains on a team view
    assert old.num_timesteps >= N_STEPS * 4 and old.rollout_buffer.obs_shape == (d + 2 * d + 2,)


class RolloutRows(BaseCallback):
    """Copies the rollout buffer's rows ``(n_steps, n_envs, D)`` and episode starts at the end of every rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[np.ndarray] = []
        self.starts: list[np.ndarray] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        assert isinstance(self.model, MAPPO)
        self.rows.append(self.model.rollout_buffer.observations.copy())
        self.starts.append(self.model.rollout_buffer.episode_starts.copy())


def test_opponent_block_is_the_opponents_observations_at_the_same_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """(c) Row t's opponent block = the shared env's defender observations at t, across an episode reset; the
    terminal rows (time-out bootstrapping) hold the defenders' terminal observations."""
    trainer = mappo_vs_ppo()
    shared = trainer.env
    recorded: list[np.ndarray] = []  # the shared env's observations: reset, then after each joint step
    terminals: list[dict[int, np.ndarray]] = []  # joint step -> slot -> terminal observation
    reset, step_wait = shared.reset, shared.step_wait

    def logged_reset() -> np.ndarray:
        obs = reset()
        recorded.append(np.array(obs))
        return obs

    def logged_step_wait() -> Any:
        obs, rewards, dones, infos = step_wait()
        recorded.append(np.array(obs))
        terminals.append({s: np.array(infos[s]["terminal_observation"]) for s in np.flatnonzero(dones).tolist()})
        return obs, rewards, dones, infos

    shared.reset, shared.step_wait = logged_reset, logged_step_wait  # type: ignore[method-assign]
    terminal_rows: list[tuple[int, int, np.ndarray]] = []  # (joint step, view slot, row)
    wrapper_step_wait = JointObservationWrapper.step_wait

    def logged_rows(self: JointObservationWrapper) -> Any:
        out = wrapper_step_wait(self)
        step = len(recorded) - 1
        terminal_rows.extend((step, s, info["terminal_observation"]) for s, info in enumerate(out[3]) if out[2][s])
        return out

    monkeypatch.setattr(JointObservationWrapper, "step_wait", logged_rows)
    rows = RolloutRows()
    trainer.learn(2 * 4 * 2 * N_STEPS, callbacks={"attacker": rows})
    model = trainer.models["attacker"]
    assert isinstance(model, MAPPO)
    own, team, opp = blocks(model)
    attackers, defenders = shared.layout.team_slots("attacker"), shared.layout.team_slots("defender")
    assert len(rows.rows) >= 2 and len(recorded) >= 2 * N_STEPS
    for r, batch in enumerate(rows.rows):
        for t in range(N_STEPS):
            at = recorded[r * N_STEPS + t]
            np.testing.assert_array_equal(batch[t][:, own], at[attackers])
            np.testing.assert_array_equal(batch[t][:, team], at[attackers].reshape(2, -1).repeat(2, axis=0))
            np.testing.assert_array_equal(batch[t][:, opp], at[defenders].reshape(2, -1).repeat(2, axis=0))
    # An episode ended at joint step 40: row 40 is the next episode's first row, with the defenders' reset observations.
    assert rows.starts[0][40].all() and not rows.starts[0][39].any()
    assert terminal_rows and {step for step, _, _ in terminal_rows} >= {40, 80}
    for step, slot, row in terminal_rows:
        copy = slot // 2
        final = np.stack([terminals[step - 1][int(s)] for s in defenders[2 * copy : 2 * copy + 2]])
        np.testing.assert_array_equal(row[opp], final.reshape(-1))
        np.testing.assert_array_equal(row[own], terminals[step - 1][int(attackers[slot])])
        assert not np.array_equal(row[opp], recorded[step][defenders[2 * copy : 2 * copy + 2]].reshape(-1))


def test_critic_reads_the_opponents_and_the_actor_does_not() -> None:
    """(b) Changing the opponents' block of the rows changes V and leaves the actor's action unchanged."""
    trainer = mappo_vs_ppo()
    trainer.learn(2 * 4 * N_STEPS)
    model = trainer.models["attacker"]
    assert isinstance(model, MAPPO)
    own, _, opp = blocks(model)
    rows = th.as_tensor(model.rollout_buffer.observations.reshape(-1, model.policy.rollout_dim)[:32])
    perturbed = rows.clone()
    perturbed[:, opp] += th.as_tensor(np.random.default_rng(0).normal(size=(32, opp.stop - opp.start)), dtype=th.float32)
    with th.no_grad():
        v, v2 = model.policy.predict_values(rows), model.policy.predict_values(perturbed)
        a, a2 = model.policy._predict(rows, deterministic=True), model.policy._predict(perturbed, deterministic=True)
        alone = model.policy._predict(rows[:, own], deterministic=True)  # what a deployed agent runs
    assert (v - v2).abs().max() > 1e-4, "the attackers' V must depend on the defenders' observations"
    th.testing.assert_close(a, a2, rtol=0, atol=0)
    th.testing.assert_close(a, alone, rtol=0, atol=0)


def test_mappo_vs_maddpg_trains_and_zips_load_alone(tmp_path: Path) -> None:
    """(d) MAPPO attackers vs MADDPG defenders train; each zip loads alone and predicts as the trained model."""
    trainer = trainer_for(TeamModelSpec(MAPPO, MAPPO_TINY, "mappo"), TeamModelSpec(MADDPG, MADDPG_TINY, "maddpg"))
    trainer.learn(2 * 4 * 150)
    attacker, defender = trainer.models["attacker"], trainer.models["defender"]
    assert isinstance(attacker, MAPPO) and isinstance(defender, MADDPG)
    assert attacker.n_opponents == 2 and defender.n_opponents == 2
    assert attacker._n_updates > 0 and defender._n_updates > 0 and trainer.stepper.n_steps >= 150
    zips = trainer.save(tmp_path, ENV_ID)
    d = int(np.prod(trainer.env.observation_space.shape or (1,)))
    obs = np.random.default_rng(0).normal(size=(6, d)).astype(np.float32)
    for team, path in zips.items():
        loaded = load(path)
        assert read_metadata(path)["team"] == team  # type: ignore[index]
        assert type(loaded) is type(trainer.models[team]) and loaded.n_opponents == 2  # type: ignore[attr-defined]
        np.testing.assert_allclose(
            loaded.predict(obs, deterministic=True)[0], trainer.models[team].predict(obs, deterministic=True)[0]
        )
        single, _ = loaded.predict(obs[0], deterministic=True)  # one agent's observation
        np.testing.assert_allclose(single, trainer.models[team].predict(obs[:1], deterministic=True)[0][0])
    mappo = load(zips["attacker"])
    assert isinstance(mappo, MAPPO) and mappo.critic_sees_opponents and mappo.policy.n_opponents == 2
    # The critic on rows [own | team | opponents | id] survives the round trip too.
    rows = th.as_tensor(attacker.rollout_buffer.observations.reshape(-1, attacker.policy.rollout_dim)[:8])
    with th.no_grad():
        th.testing.assert_close(mappo.policy.predict_values(rows), attacker.policy.predict_values(rows))


def test_mappo_team_checkpoint_resumes_exactly(tmp_path: Path) -> None:
    """A team checkpoint of MAPPO (rollout rows as its last observations) vs MADDPG resumes in the same env to the
    very parameters of the uninterrupted run."""
    small = {**MAPPO_TINY, "n_steps": 8, "batch_size": 16}
    slots, horizon, freq = 2 * 4, 2 * 4 * 160, 2 * 4 * 60

    def make() -> TeamTrainer:
        return trainer_for(TeamModelSpec(MAPPO, small, "mappo"), TeamModelSpec(MADDPG, MADDPG_TINY, "maddpg"))

    reference = make()
    ref_ckpt = TeamCheckpointer(reference, tmp_path / "reference", freq)
    reference.learn(horizon, callbacks=ref_ckpt.callbacks())
    split = make()
    checkpointer = TeamCheckpointer(split, tmp_path / "split", freq)
    stops = {team: [callback, InterruptAfterCheckpoint(checkpointer)] for team, callback in checkpointer.callbacks().items()}
    with pytest.raises(Interrupted):
        split.learn(horizon, callbacks=stops)
    assert checkpointer.saved and split.stepper.n_steps < horizon // slots
    trainer, _ = resume_teams(tmp_path / "split", split.env, force_reset=False)
    trainer.learn(
        horizon, callbacks=TeamCheckpointer(trainer, tmp_path / "split", freq).callbacks(), reset_num_timesteps=False
    )
    assert trainer.stepper.n_steps == reference.stepper.n_steps
    for team in trainer.teams:
        resumed, ref = trainer.models[team].policy.state_dict(), reference.models[team].policy.state_dict()
        assert max(float((resumed[k] - ref[k]).abs().max()) for k in ref) == 0.0, team
