"""
Throughput of MADDPG's learner on the 5v3 zoo config as it was when issue 23 was filed (one gradient step of 1024 per
env step: Table 2's ``maddpg_tuned`` row; the block now takes two of 512), the learner of the issue's filing against
today's, as ratios measured in one run.

Set-ups (``--paths``), each on the same model and replay buffer:

- ``issue``: the learner when issue 23 was filed (commit 87d1a56): autograd's gradients, the centralized critic
  evaluated literally (MADDPG eq. 22, ``q_net`` on N copies of the joint input with a one-hot agent id) and the
  replay buffer's per-slot gather. It is emulated here on today's model; on the same state, samples and noise it
  learns the parameters of that commit's code bit for bit, at the same speed.
- ``autograd``: the factorized critic (its first layer's joint part once per sample, 1e33d45) with autograd's
  gradients and the per-slot gather.
- ``current``: the package's learner (:class:`~sb3_marl.maddpg.fused_step.FusedStep`, flat parameter buffers,
  block gathers with ``np.take``).

``--threads`` gives torch's intra-op threads of each set-up (``th.set_num_threads``; 1 is the trainer's default
``--num-threads 1``; with 2 the results are not bit-identical to 1 thread's). ``--learner-threads`` gives the current
learner's ``learner_threads`` (a set-up per value, named ``current_<threads>t_lt<n>``): the gradient passes on that many
threads with the one-thread numbers (:mod:`sb3_marl.maddpg.threads`).

Each round times, for every set-up in turn (the order reversed every other round, so that machine noise hits all
of them): the learner alone (``train()`` for ``--gradient-steps`` gradient steps on the filled buffer) and a short
training run (``learn()`` for ``--steps`` agent-steps: env steps, replay and learning as in ``train.py``). It reports
per set-up the medians over the rounds of gradient steps/s and agent-steps/s (wall clock; and per CPU second of
the process), and the medians of the per-round ratios against the first set-up (``--paths`` and ``--threads`` first
values). With the zoo config (train_freq 1, gradient_steps 1, 16 copies x 3 defenders) one gradient step is taken
per 48 agent-steps, so the learner's agent-steps/s are 48 x its gradient steps/s: the rate a run would reach if
collecting cost nothing.

``--fill`` fills that share of the replay buffer with copies of the collected transitions before timing (a run of
the zoo budget samples from a buffer that grows to full, half full on average; a buffer of ``learning_starts``
transitions fits in the caches and makes sampling look cheap).

Run (quiet machine): ``python benchmarks/maddpg_throughput.py --learner-threads 1 2`` (about a minute); the last line
is one JSON object.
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
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecNormalize

from sb3_marl import MADDPG, make_vec_env
from sb3_marl.common.joint_replay_buffer import JointReplayBuffer, JointSamples
from sb3_marl.config import load_hyperparams
from sb3_marl.experiments.table2.grid import GRID
from sb3_marl.maddpg.policies import MADDPGCritic

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "DefenseAttack-5v3-v0"
PATHS = ("issue", "autograd", "current")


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
        if path != "current":
            stack.enter_context(autograd_learner(model))
        if path == "issue":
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
    """:return: MADDPG on the 5v3 zoo config with the issue's updates (``maddpg_tuned``'s), past its
    ``learning_starts`` (so every step trains), with ``fill`` of its replay buffer filled (:func:`fill_buffer`)"""
    hyperparams, _ = load_hyperparams(ROOT / "zoo_configs" / "maddpg.yml", "maddpg", ENV_ID, algo_class=MADDPG)
    hyperparams = {**hyperparams, **GRID["maddpg_tuned"].hyperparams}
    n_envs = int(hyperparams.pop("n_envs", 1))
    hyperparams.pop("n_timesteps", None)
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=hyperparams.pop("env_kwargs", None) or {})
    model = MADDPG(env=env, seed=seed, **hyperparams)
    model.learn(int(model.learning_starts) + env.num_envs)
    fill_buffer(model.replay_buffer, fill)
    return model


#: what a round times: the learner alone (gradient steps) and a short training run (agent-steps)
PARTS = ("learner", "training")


def timed(model: MADDPG, part: str, amount: int) -> tuple[float, float]:
    """:return: wall and CPU seconds of ``amount`` gradient steps (``learner``) or agent-steps (``training``)"""
    start, start_cpu = time.perf_counter(), time.process_time()
    if part == "learner":
        model.train(amount, model.batch_size)
    else:
        model.learn(amount, reset_num_timesteps=False)
    return time.perf_counter() - start, time.process_time() - start_cpu


def summary(rates: dict[str, list[float]], base: str) -> dict[str, dict[str, Any]]:
    """:return: per set-up the median rate, the rounds and the median of the per-round ratios against ``base``"""
    return {
        key: {
            "median": statistics.median(values),
            "rounds": values,
            # each round's blocks ran back to back: the median of the per-round ratios
            "ratio": statistics.median(a / b for a, b in zip(values, rates[base], strict=True)),
        }
        for key, values in rates.items()
    }


def table(result: dict[str, Any]) -> str:
    """:return: the set-ups' medians and ratios as a text table"""
    lines = [
        f"{ENV_ID}, {result['rounds']} rounds; learner: {result['gradient_steps']} gradient steps of batch "
        f"{result['batch_size']} (x{result['agent_steps_per_update']} agent-steps each); training: {result['steps']} "
        f"agent-steps; buffer {result['buffer_rows']} rows; ratios against {result['baseline']} (medians of per-round ratios)"
    ]
    header = f"{'set-up':<14}{'steps/s':>9}{'ratio':>7}{'per CPU s':>11}{'ratio':>7}  rounds (wall)"
    for part, unit in (("learner", "gradient steps"), ("training", "agent-steps")):
        lines += [
            f"{part} ({unit}; agent-steps/s = {result['agent_steps_per_update']} x gradient steps/s)"
            if part == "learner"
            else f"{part} ({unit})",
            header,
        ]
        for key, row in result[part].items():
            cpu = result[f"{part}_cpu"][key]
            rounds = " ".join(f"{rate:.0f}" if rate >= 100 else f"{rate:.1f}" for rate in row["rounds"])
            lines.append(
                f"{key:<14}{row['median']:>9.1f}{row['ratio']:>7.2f}{cpu['median']:>11.1f}{cpu['ratio']:>7.2f}  {rounds}"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """
    :param argv: ``--paths``, ``--threads``, ``--learner-threads``, ``--rounds``, ``--gradient-steps``, ``--steps``,
        ``--fill``
    :return: per part (``learner``: gradient steps/s; ``training``: agent-steps/s; ``*_cpu``: per CPU second) and
        set-up (``<path>_<threads>t[_lt<learner threads>]``) the median rate over the rounds, each round's rate and
        the median of the per-round ratios against the first set-up
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--paths", nargs="+", choices=PATHS, default=["issue", "current"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1], help="torch intra-op threads per set-up")
    parser.add_argument(
        "--learner-threads", type=int, nargs="+", default=[1], help="MADDPG learner_threads of the current learner's set-ups"
    )
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--gradient-steps", type=int, default=48, help="gradient steps per timed learner block")
    parser.add_argument("--steps", type=int, default=4800, help="agent-steps per timed training block")
    parser.add_argument("--fill", type=float, default=0.5, help="share of the replay buffer filled before timing")
    args = parser.parse_args(argv)
    if min(args.rounds, args.gradient_steps, args.steps, *args.threads, *args.learner_threads) < 1:
        parser.error("--rounds, --gradient-steps, --steps, --threads and --learner-threads must be >= 1")
    threads_before = th.get_num_threads()
    model = build_model(fill=args.fill)
    setups = [
        (f"{path}_{threads}t" + (f"_lt{learner_threads}" if learner_threads > 1 else ""), path, threads, learner_threads)
        for threads in args.threads
        for path in args.paths
        for learner_threads in (args.learner_threads if path == "current" else [1])
    ]
    amounts = {"learner": args.gradient_steps, "training": args.steps}
    wall: dict[str, dict[str, list[float]]] = {part: {setup[0]: [] for setup in setups} for part in PARTS}
    cpu: dict[str, dict[str, list[float]]] = {part: {setup[0]: [] for setup in setups} for part in PARTS}
    try:
        for _, path, threads, learner_threads in setups:  # untimed warm-up of each set-up
            th.set_num_threads(threads)
            model.learner_threads = learner_threads
            with learner(model, path):
                model.train(4, model.batch_size)
                model.learn(model.n_envs * 4, reset_num_timesteps=False)
        for round_ in range(args.rounds):
            for key, path, threads, learner_threads in setups[:: 1 if round_ % 2 == 0 else -1]:
                th.set_num_threads(threads)
                model.learner_threads = learner_threads
                with learner(model, path):
                    for part in PARTS:
                        seconds, cpu_seconds = timed(model, part, amounts[part])
                        wall[part][key].append(amounts[part] / seconds)
                        cpu[part][key].append(amounts[part] / cpu_seconds)
    finally:
        th.set_num_threads(threads_before)
        model.learner_threads = 1
    base = setups[0][0]
    buffer = model.replay_buffer
    train_freq = model.train_freq
    assert isinstance(train_freq, TrainFreq) and train_freq.unit == TrainFrequencyUnit.STEP, "a step train_freq"
    result: dict[str, Any] = {
        "rounds": args.rounds,
        "gradient_steps": args.gradient_steps,
        "steps": args.steps,
        "batch_size": model.batch_size,
        "agent_steps_per_update": model.n_envs * train_freq.frequency // max(model.gradient_steps, 1),
        "buffer_rows": buffer.buffer_size if buffer.full else buffer.pos,
        "baseline": base,
    }
    for part in PARTS:
        result[part] = summary(wall[part], base)
        result[f"{part}_cpu"] = summary(cpu[part], base)
    print(table(result))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
