"""
Behaviour-cloning start of a team's actor from a scripted policy of the env (``teams.<team>.clone_policy: NAME``,
``clone_steps: N`` in ``zoo_configs/teams.yml``, or ``-params attacker.clone_policy:rule``).

Before a team run learns, the team's freshly built MADDPG/DDPG actor is fitted to the env's scripted policy (e.g. the
defense game's ``rule`` attackers: full thrust straight at the zone), so that the learned team starts at least as
strong as the scripted one and reinforcement learning refines it from there (e.g. with ``critic_warmup``, so that
its new critic learns the cloned policy's values before it steers the actor).

The data come from a copy of the run's env (same id and kwargs, no monitor file, so the training curves hold only
training episodes), played for ``clone_steps`` env steps: the cloned team executes the scripted actions, replaced by a
random simplex action with probability :data:`CLONE_NOISE` per agent and step so that the data also cover states off
the scripted path (DART-style noise injection); the other team plays its own model, sampling as in training (after
its warm start, if it has one). The target at every visited observation is the scripted action, a point of the
5-way simplex, and the loss is the cross-entropy between it and the actor's ``softmax(logits)`` (the MADDPG actor's
deterministic action, SPEC 0.2). The actor target gets the fitted weights; the critic and the optimizers stay as built.

A plain supervised loop is used rather than ``imitation``'s BC: that library trains SB3 ``ActorCriticPolicy``
distributions, not the logits of this package's MADDPG actor, and would add a dependency for some twenty lines.

A resumed team run loads its models from a team checkpoint and never calls this: the clone is fitted once, when a run
starts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_marl.common.joint_actor import JointActorModel
from sb3_marl.maddpg import MADDPG
from sb3_marl.vec_env.base import MultiAgentVecEnv

#: The team key of a clone (:class:`sb3_marl.teams.schema.Clone`), named by the messages.
CLONE_POLICY_KEY = "clone_policy"
#: Probability, per agent and step, that the cloned team executes a random simplex action instead of the scripted one.
CLONE_NOISE = 0.3
#: Gradient steps (default of ``clone_gradient_steps``), minibatch size and Adam learning rate of the fit (the steps,
#: not passes over the data, set its length: a few thousand steps fit the rule to an L1 distance of about 0.02 whatever
#: the amount of data; the evasive policy, which bends near defenders, needs more data, steps and a wider actor).
CLONE_GRADIENT_STEPS, CLONE_BATCH, CLONE_LR = 3000, 1024, 1e-3
#: Share of the samples held out to report the fit.
HELD_OUT = 0.1


def scripted_labeller(env: MultiAgentVecEnv, team: str, policy: str) -> Callable[[th.Tensor], th.Tensor]:
    """
    The actions a scripted policy of the env takes for a team's observations, as the labels of MADDPG's Q-filtered
    cloning term (``bc_policy``, :mod:`sb3_marl.maddpg.q_filter`).

    :param env: the shared env of a team run (every team's agents)
    :param team: the team whose observations are labelled
    :param policy: a scripted policy of the env (``reference_policies`` of its class, e.g. ``rule``); it must act on
        each observation alone (no state)
    :return: ``observations (..., obs_dim) -> actions (..., action_dim)``, on the observations' device
    :raises CloneError: for an unknown or a stateful policy
    """
    from sb3_marl.evaluation import ReferencePolicy, reference_policy  # imports the envs' registry

    try:
        scripted = reference_policy(env, policy)
    except ValueError as err:
        raise CloneError(f"teams.{team}.bc_policy: {err}") from err
    assert isinstance(scripted, ReferencePolicy)
    if scripted.instance is not None:
        raise CloneError(f"teams.{team}.bc_policy: {policy!r} keeps a state across steps; name a stateless policy")

    def label(observations: th.Tensor) -> th.Tensor:
        rows = observations.reshape(-1, observations.shape[-1]).detach().cpu().numpy()
        actions = np.asarray(scripted.function(scripted.config, rows, [team] * len(rows)), dtype=np.float32)
        return th.as_tensor(actions, device=observations.device).reshape(*observations.shape[:-1], -1)

    return label


class CloneError(ValueError):
    """A team model or a policy that cannot be behaviour-cloned."""


def collect_clone_data(
    env: MultiAgentVecEnv,
    models: Mapping[str, BaseAlgorithm],
    team: str,
    policy: str,
    steps: int,
    seed: int | None = None,
    noise: float = CLONE_NOISE,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Play ``env`` with the scripted policy on ``team`` (with noise) and the models on the other teams.

    :param env: a fresh shared env (every team's agents), e.g. ``make_vec_env("DefenseAttackTeams-5v3-v0")``
    :param models: team -> model (the other teams act with theirs, sampling)
    :param team: the cloned team
    :param policy: a scripted policy of the env (``reference_policies`` of its class, e.g. ``rule``)
    :param steps: env steps (all copies at once)
    :param seed: seed of the env and of the noise
    :param noise: probability of a random simplex action per agent and step
    :return: ``(observations, scripted actions)`` of the team's slots, ``(steps * slots, obs_dim)`` and
        ``(steps * slots, action_dim)``
    """
    from sb3_marl.evaluation import reference_policy  # imports the envs' registry

    try:
        scripted = reference_policy(env, policy)
    except ValueError as err:
        raise CloneError(f"teams.{team}.{CLONE_POLICY_KEY}: {err}") from err
    layout = env.layout
    own = layout.team_slots(team)
    others = {other: layout.team_slots(other) for other in layout.team_names if other != team}
    rng = np.random.default_rng(seed)
    if seed is not None:
        env.seed(seed)
    obs = env.reset()
    inputs, targets = [], []
    for _ in range(int(steps)):
        joint = np.asarray(scripted(obs, None, np.zeros(len(obs), dtype=bool))[0], dtype=np.float32)
        inputs.append(obs[own].copy())
        targets.append(joint[own].copy())
        explore = rng.random(len(own)) < noise
        joint[own[explore]] = rng.dirichlet(np.ones(joint.shape[1]), size=int(explore.sum())).astype(np.float32)
        for other, slots in others.items():
            joint[slots] = np.asarray(models[other].predict(obs[slots], deterministic=False)[0], dtype=np.float32)
        obs, _, _, _ = env.step(joint)
    return np.concatenate(inputs).astype(np.float32), np.concatenate(targets).astype(np.float32)


def fit_actor(
    model: MADDPG,
    observations: np.ndarray,
    targets: np.ndarray,
    seed: int | None = None,
    gradient_steps: int = CLONE_GRADIENT_STEPS,
    batch_size: int = CLONE_BATCH,
    learning_rate: float = CLONE_LR,
) -> dict[str, float]:
    """
    Fit a MADDPG actor's ``softmax(logits)`` to simplex targets (cross-entropy), then copy it into the actor target.

    :param model: the team's MADDPG/DDPG model
    :param observations: ``(K, obs_dim)``
    :param targets: ``(K, action_dim)`` points of the simplex
    :param seed: seed of the split and the minibatch order
    :param gradient_steps: Adam steps
    :param batch_size: minibatch size (drawn uniformly with replacement from the training part)
    :param learning_rate: Adam's learning rate
    :return: ``loss_before`` / ``loss_after`` (held-out cross-entropy) and ``l1_after`` (held-out mean L1 distance
        between the actor's softmax and the scripted action; 0 is a perfect copy, 2 the largest possible)
    """
    generator = th.Generator().manual_seed(0 if seed is None else int(seed))
    device = model.device
    x = th.as_tensor(observations, device=device)
    y = th.as_tensor(targets, device=device)
    order = th.randperm(len(x), generator=generator).to(device)
    n_held = max(1, int(len(x) * HELD_OUT))
    held, train = order[:n_held], order[n_held:]
    actor = model.policy.actor

    def held_out() -> tuple[float, float]:
        with th.no_grad():
            logits = actor(x[held])
            loss = -(y[held] * F.log_softmax(logits, dim=-1)).sum(-1).mean()
            l1 = (th.softmax(logits, dim=-1) - y[held]).abs().sum(-1).mean()
        return float(loss), float(l1)

    loss_before, _ = held_out()
    optimizer = th.optim.Adam(actor.parameters(), lr=learning_rate)
    for _ in range(int(gradient_steps)):
        batch = train[th.randint(len(train), (int(batch_size),), generator=generator).to(device)]
        loss = -(y[batch] * F.log_softmax(actor(x[batch]), dim=-1)).sum(-1).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.policy.actor_target.load_state_dict(actor.state_dict())
    loss_after, l1_after = held_out()
    return {"loss_before": loss_before, "loss_after": loss_after, "l1_after": l1_after}


def clone_scripted_actor(
    models: Mapping[str, BaseAlgorithm],
    data_env: MultiAgentVecEnv,
    team: str,
    policy: str,
    steps: int,
    seed: int | None = None,
    gradient_steps: int = CLONE_GRADIENT_STEPS,
) -> dict[str, Any]:
    """
    Behaviour-clone a team's actor from a scripted policy of the env.

    :param models: team -> model (the cloned team's is a freshly built MADDPG/DDPG)
    :param data_env: a fresh copy of the run's shared env for the data (closed here)
    :param team: the cloned team
    :param policy: the scripted policy (``clone_policy``)
    :param steps: env steps of data (``clone_steps``)
    :param seed: seed of the data and the fit
    :param gradient_steps: Adam steps of the fit (``clone_gradient_steps``)
    :return: ``policy``, ``steps``, ``gradient_steps``, ``samples`` and the fit's figures (:func:`fit_actor`)
    :raises CloneError: for another algorithm or an unknown policy
    """
    model = models[team]
    if not isinstance(model, JointActorModel):
        raise CloneError(
            f"teams.{team}.{CLONE_POLICY_KEY} needs a MADDPG/DDPG model (an actor of logits over the simplex); the "
            f"{team} team's model is a {type(model).__name__}: remove {CLONE_POLICY_KEY} or change teams.{team}.algo"
        )
    try:
        observations, targets = collect_clone_data(data_env, models, team, policy, steps, seed)
    finally:
        data_env.close()
    fit = fit_actor(cast(MADDPG, model), observations, targets, seed, gradient_steps=gradient_steps)
    return {
        "policy": policy,
        "steps": int(steps),
        "gradient_steps": int(gradient_steps),
        "samples": len(observations),
        **fit,
    }
