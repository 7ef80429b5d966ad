"""
Training throughput of MADDPG on the 5v3 zoo config: the learner as it was before the hand-written gradient step
(``autograd``: autograd's gradients, the replay buffer's per-slot gather) against the package's (``fused``:
:class:`~sb3_marl.maddpg.fused_step.FusedStep`, block gathers), and optionally the
centralized critic evaluated literally (``literal``: MADDPG eq. 22, ``q_net`` on N copies of the joint input, in the
autograd learner), in one process: the set-ups take turns on the same model (A B, B A, ...) so that machine noise
hits all of them, and each one's median over the rounds is reported.

``python benchmarks/maddpg_throughput.py [--paths autograd fused] [--threads 1 2] [--rounds 5] [--steps 4096]
[--fill 0.5]`` prints agent-steps/s (wall clock) and agent-steps per CPU second of each set-up (medians over the
rounds), and their ratios against the first path with the first thread count (medians of the per-round ratios).
``--fill`` fills that share of the replay buffer with copies of the collected transitions before timing (a run of
the zoo budget samples from a buffer that grows to full, half full on average; a buffer of ``learning_starts``
transitions fits in the caches and makes sampling look cheap).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import VecNormalize

from sb3_marl import MADDPG, make_vec_env
from sb3_marl.common.joint_replay_buffer import JointReplayBuffer, JointSamples
from sb3_marl.config import load_hyperparams
from sb3_marl.maddpg.policies import MADDPGCritic

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "DefenseAttack-5v3-v0"
PATHS = ("literal", "autograd", "fused")


def literal_q(
    critic: MADDPGCritic,
    obs: th.Tensor,
    actions: th.Tensor,
    opp_obs: th.Tensor | None = None,
    opp_actions: th.Tensor | None = None,
) -> th.Tensor:
    """``Q_j(o_1..o_N, a_1..a_N, onehot(j))`` by running ``q_net`` on each agent's full input (centralized critic)."""
    batch = obs.shape[0]
    joint = th.cat([critic._joint_obs(obs, opp_obs), actions.reshape(batch, -1), critic._opp_actions(opp_actions, batch)], -1)
    inputs = th.cat([joint[:, None, :].expand(-1, critic.n_agents, -1), critic.agent_ids.expand(batch, -1, -1)], dim=-1)
    return critic.q_net(inputs).squeeze(-1)


def literal_own_action_q(
    critic: MADDPGCritic,
    obs: th.Tensor,
    actions: th.Tensor,
    own: th.Tensor,
    opp_obs: th.Tensor | None = None,
    opp_actions: th.Tensor | None = None,
) -> th.Tensor:
    """``Q_j(o, a_1..own_j..a_N)`` by building each agent's input with its own action replaced (centralized critic)."""
    n, batch = critic.n_agents, obs.shape[0]
    eye = critic.agent_ids[None, :, :, None]
    replaced = actions[:, None] * (1 - eye) + own[:, :, None] * eye  # (B, N: whose Q, N: which slot, a)
    joint = th.cat(
        [
            critic._joint_obs(obs, opp_obs)[:, None, :].expand(-1, n, -1),
            replaced.reshape(batch, n, -1),
            critic._opp_actions(opp_actions, batch)[:, None, :].expand(-1, n, -1),
            critic.agent_ids.expand(batch, -1, -1),
        ],
        dim=-1,
    )
    return critic.q_net(joint).squeeze(-1)


@contextlib.contextmanager
def literal_critic() -> Iterator[None]:
    """Within the block, every centralized ``MADDPGCritic`` evaluates eq. 22 literally."""
    forward, own_action_q = MADDPGCritic.forward, MADDPGCritic.own_action_q

    def patched_forward(self: MADDPGCritic, obs: th.Tensor, actions: th.Tensor, *rest: Any) -> th.Tensor:
        return forward(self, obs, actions, *rest) if self.local else literal_q(self, obs, actions, *rest)

    def patched_own(self: MADDPGCritic, obs: th.Tensor, actions: th.Tensor, own: th.Tensor, *rest: Any) -> th.Tensor:
        return (
            own_action_q(self, obs, actions, own, *rest)
            if self.local
            else literal_own_action_q(self, obs, actions, own, *rest)
        )

    MADDPGCritic.forward = patched_forward  # type: ignore[method-assign,assignment]
    MADDPGCritic.own_action_q = patched_own  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        MADDPGCritic.forward = forward  # type: ignore[method-assign]
        MADDPGCritic.own_action_q = own_action_q  # type: ignore[method-assign]


def per_slot_sample_joint(self: JointReplayBuffer, batch_size: int, env: VecNormalize | None = None) -> JointSamples:
    """``JointReplayBuffer.sample_joint`` as it was: a fancy index per (sample, agent) slot, then copies to torch (the
    same random draws and samples as the block gather; without opponents)."""
    upper = self.buffer_size if self.full else self.pos
    if self.optimize_memory_usage and self.full:
        steps = (np.random.randint(1, self.buffer_size, size=batch_size) + self.pos) % self.buffer_size
    else:
        steps = np.random.randint(0, upper, size=batch_size)
    copies = np.random.randint(0, self.n_copies, size=batch_size)
    slots = copies[:, None] * self.n_agents + np.arange(self.n_agents)[None, :]
    rows = steps[:, None]
    obs = self.observations[rows, slots]
    if self.optimize_memory_usage:
        next_obs = self.observations[(rows + 1) % self.buffer_size, slots]
    else:
        next_obs = self.next_observations[rows, slots]
    dones = self.dones[rows, slots] * (1 - self.timeouts[rows, slots])
    data = (
        self._normalize_obs(obs, env),
        self.actions[rows, slots],
        self._normalize_obs(next_obs, env),
        dones,
        self._normalize_reward(self.rewards[rows, slots], env),
    )
    active = {"active": self.to_torch(self.agent_active[steps, copies].astype(np.float32))} if self.track_active else {}
    return JointSamples(*tuple(map(self.to_torch, data)), **active)


@contextlib.contextmanager
def autograd_learner(model: MADDPG) -> Iterator[None]:
    """Within the block, ``model`` learns as before the fused step: :meth:`MADDPG._train_autograd` and the per-slot
    gather."""
    if model.n_opponents:
        raise ValueError("the per-slot gather of the benchmark has no opponents")
    train, sample = MADDPG.train, JointReplayBuffer.sample_joint
    MADDPG.train = MADDPG._train_autograd  # type: ignore[method-assign]
    JointReplayBuffer.sample_joint = per_slot_sample_joint  # type: ignore[method-assign]
    try:
        yield
    finally:
        MADDPG.train = train  # type: ignore[method-assign]
        JointReplayBuffer.sample_joint = sample  # type: ignore[method-assign]


@contextlib.contextmanager
def learner(model: MADDPG, path: str) -> Iterator[None]:
    """Within the block, ``model`` learns with ``path`` (one of :data:`PATHS`)."""
    with contextlib.ExitStack() as stack:
        if path != "fused":
            stack.enter_context(autograd_learner(model))
        if path == "literal":
            stack.enter_context(literal_critic())
        yield


def fill_buffer(buffer: JointReplayBuffer, share: float) -> None:
    """Fill ``share`` of the buffer's rows with copies of the transitions collected so far."""
    rows = min(int(share * buffer.buffer_size), buffer.buffer_size)
    if rows <= buffer.pos or buffer.full:
        return
    names = ["observations", "actions", "rewards", "dones", "timeouts"]
    names += [] if buffer.optimize_memory_usage else ["next_observations"]
    names += ["agent_active"] if buffer.track_active else []
    index = np.arange(rows) % buffer.pos
    for name in names:
        array = getattr(buffer, name)
        array[buffer.pos : rows] = array[index[buffer.pos :]]
    buffer.pos = rows % buffer.buffer_size
    buffer.full = rows == buffer.buffer_size


def build_model(seed: int = 0, fill: float = 0.0) -> MADDPG:
    """:return: MADDPG on the 5v3 zoo config, past its ``learning_starts`` (so every step trains), with ``fill`` of
    its replay buffer filled (:func:`fill_buffer`)"""
    hyperparams, _ = load_hyperparams(ROOT / "zoo_configs" / "maddpg.yml", "maddpg", ENV_ID, algo_class=MADDPG)
    hyperparams = dict(hyperparams)
    n_envs = int(hyperparams.pop("n_envs", 1))
    hyperparams.pop("n_timesteps", None)
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=hyperparams.pop("env_kwargs", None) or {})
    model = MADDPG(env=env, seed=seed, **hyperparams)
    model.learn(int(model.learning_starts) + env.num_envs)
    fill_buffer(model.replay_buffer, fill)
    return model


def table(result: dict[str, Any]) -> str:
    """:return: the set-ups' medians and ratios as a text table"""
    lines = [f"{ENV_ID}, {result['rounds']} rounds x {result['steps']} agent-steps, buffer {result['buffer_rows']} rows"]
    lines.append(f"{'set-up':<14}{'agent-steps/s':>15}{'ratio':>8}{'per CPU s':>12}{'ratio':>8}  rounds (agent-steps/s)")
    for key, row in result["setups"].items():
        rounds = " ".join(f"{rate:.0f}" for rate in row["rounds"])
        lines.append(
            f"{key:<14}{row['agent_steps_per_s']:>15.0f}{row['ratio']:>8.2f}"
            f"{row['agent_steps_per_cpu_s']:>12.0f}{row['cpu_ratio']:>8.2f}  {rounds}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """
    :param argv: ``--paths``, ``--threads``, ``--rounds``, ``--steps`` (agent-steps per timed block), ``--fill``
    :return: per set-up (``<path>_<threads>t``) the median agent-steps/s over the rounds (wall clock and process
        CPU time), each round's rates and the medians of the per-round ratios against the first set-up
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1] if __doc__ else None)
    parser.add_argument("--paths", nargs="+", choices=PATHS, default=["autograd", "fused"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=4096, help="agent-steps per timed block")
    parser.add_argument("--fill", type=float, default=0.5, help="share of the replay buffer filled before timing")
    args = parser.parse_args(argv)
    threads_before = th.get_num_threads()
    model = build_model(fill=args.fill)
    setups = [(f"{path}_{threads}t", path, threads) for threads in args.threads for path in args.paths]
    wall: dict[str, list[float]] = {key: [] for key, _, _ in setups}
    cpu: dict[str, list[float]] = {key: [] for key, _, _ in setups}
    try:
        for _, path, threads in setups:  # untimed warm-up of each set-up
            th.set_num_threads(threads)
            with learner(model, path):
                model.learn(model.n_envs * 4, reset_num_timesteps=False)
        for round_ in range(args.rounds):
            for key, path, threads in setups[:: 1 if round_ % 2 == 0 else -1]:
                th.set_num_threads(threads)
                with learner(model, path):
                    start, start_cpu = time.perf_counter(), time.process_time()
                    model.learn(args.steps, reset_num_timesteps=False)
                    wall[key].append(args.steps / (time.perf_counter() - start))
                    cpu[key].append(args.steps / (time.process_time() - start_cpu))
    finally:
        th.set_num_threads(threads_before)
    base = setups[0][0]
    rows: dict[str, dict[str, Any]] = {}
    for key, _, _ in setups:
        rows[key] = {
            "agent_steps_per_s": statistics.median(wall[key]),
            "agent_steps_per_cpu_s": statistics.median(cpu[key]),
            "rounds": wall[key],
            "cpu_rounds": cpu[key],
            # each round's blocks ran back to back: the median of the per-round ratios
            "ratio": statistics.median(a / b for a, b in zip(wall[key], wall[base], strict=True)),
            "cpu_ratio": statistics.median(a / b for a, b in zip(cpu[key], cpu[base], strict=True)),
        }
    buffer = model.replay_buffer
    result = {
        "rounds": args.rounds,
        "steps": args.steps,
        "buffer_rows": buffer.buffer_size if buffer.full else buffer.pos,
        "baseline": base,
        "setups": rows,
    }
    print(table(result))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
