"""
Why do learned MADDPG attackers hit less than the rule? Two measurements on a trained attacker zip, against any
defenders (a zip or ``greedy``), on fixed seeds:

1. **Stop profile**: for the attackers still active, per 10-step window of the episode, the share whose deterministic
   action is ``stop`` (the argmax of the actor's logits) and the mean ``stop`` probability of the actor's softmax.
2. **Action gap at a step t0**: for every active attacker j, how much better heading straight at the zone (the rule's
   action) is than ``stop`` for one step, the rest of the episode played by the policies, measured twice:
   - ``critic``: ``Q_j(o, a_j = rule) - Q_j(o, a_j = stop)`` of the attackers' own centralized critic (the others'
     actions as played);
   - ``mc``: the Monte Carlo value of the same counterfactual: the env is copied at t0 (``copy.deepcopy``), agent j
     alone takes the rule's or the stop action there, and the discounted return (the model's ``gamma``, the env's
     training reward) of agent j is compared; the standard error is over the (copy, attacker) pairs.

The actor follows the critic's action gradient, so a critic whose gap is far below the Monte Carlo one (or of the
wrong sign) steers the attackers away from the zone even where heading in is better.

``python -m sb3_marl.experiments.table3.attacker_diagnosis --attacker A.zip --defender D.zip [--t0 3 12 25] [--json]``
"""

from __future__ import annotations

import argparse
import copy
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from envs.defense_attack.policies import direction_to_simplex, rule_attacker
from sb3_marl.common.joint_actor import JointActorModel
from sb3_marl.maddpg import MADDPG
from sb3_marl.team_evaluation import build_pairing, teams_env_id

STOP = 4
WINDOW = 10
EVAL_SEED = 10000


def _active(infos: list[dict[str, Any]], n_agents: int, n_copies: int, n_attackers: int) -> np.ndarray:
    """:return: ``(copies, attackers)``: which attackers are still active (the env's ``active`` info)"""
    if not infos:
        return np.ones((n_copies, n_attackers), dtype=bool)
    return np.stack([np.asarray(infos[c * n_agents]["active"], dtype=bool) for c in range(n_copies)])


def diagnose(
    attacker: str | Path,
    defender: str | Path,
    scenario: str,
    t0: Sequence[int] = (3, 12, 25),
    copies: int = 64,
    seed: int = EVAL_SEED,
) -> dict[str, Any]:
    """
    :param attacker: a learned attacker zip (MADDPG with a centralized critic that sees the defenders)
    :param defender: a defender zip or ``greedy``
    :param scenario: ``<N>v<M>``
    :param t0: steps at which the action gap is measured
    :param copies: env copies (one episode each)
    :param seed: seed of the copies
    :return: ``stop_profile`` (per window: ``start``, ``active``, ``stop_argmax``, ``p_stop``) and ``gaps`` (per t0:
        ``t0``, ``active``, ``critic``, ``mc``, ``mc_se``)
    """
    pairing = build_pairing(teams_env_id(scenario), attacker, defender, n_envs=copies, seed=seed)
    env, policy = pairing.env, pairing.policy
    model: MADDPG = policy.sides["attacker"]
    if not isinstance(model, JointActorModel) or not model.n_opponents:
        raise ValueError(f"{attacker}: need a MADDPG attacker zip of a team run (its critic sees the defenders)")
    layout = env.layout
    att = layout.team_slots("attacker")
    n_att = len(att) // copies
    horizon = int(env.get_attr("config")[0].max_cycles)
    gamma = float(model.gamma)
    obs = env.reset()
    infos: list[dict[str, Any]] = []
    profile: dict[int, list[np.ndarray]] = {}
    gaps = []
    for t in range(horizon):
        actions, _ = policy(obs, None, np.zeros(len(obs), dtype=bool))
        active = _active(infos, layout.n_agents, copies, n_att)
        with th.no_grad():
            probs = th.softmax(model.policy.actor(th.as_tensor(obs[att], device=model.device)), dim=-1).cpu().numpy()
        profile.setdefault(t // WINDOW, []).append(probs[active.reshape(-1)])
        if t in t0 and active.any():
            gaps.append({"t0": t, "active": int(active.sum()), **_gaps(env, policy, model, obs, actions, active, gamma)})
        obs, _, _, infos = env.step(actions)
        infos = list(infos)
    env.close()
    stop_profile = []
    for window, chunks in sorted(profile.items()):
        p = np.concatenate(chunks) if chunks else np.zeros((0, 5))
        stop_profile.append(
            {
                "start": window * WINDOW,
                "active": len(p),
                "stop_argmax": float((p.argmax(axis=1) == STOP).mean()) if len(p) else float("nan"),
                "p_stop": float(p[:, STOP].mean()) if len(p) else float("nan"),
            }
        )
    return {"attacker": str(attacker), "defender": str(defender), "gamma": gamma, "stop_profile": stop_profile, "gaps": gaps}


def _gaps(
    env: Any, policy: Any, model: MADDPG, obs: np.ndarray, actions: np.ndarray, active: np.ndarray, gamma: float
) -> dict[str, float]:
    """Critic and Monte Carlo values of ``rule - stop`` for one step of each active attacker (see the module)."""
    layout = env.layout
    copies = layout.n_copies
    att, dfn = layout.team_slots("attacker"), layout.team_slots("defender")
    n_att = len(att) // copies

    def as_t(x: np.ndarray) -> th.Tensor:
        return th.as_tensor(np.asarray(x, dtype=np.float32), device=model.device)

    o_att, a_att = as_t(obs[att]).reshape(copies, n_att, -1), as_t(actions[att]).reshape(copies, n_att, -1)
    o_def, a_def = as_t(obs[dfn]).reshape(copies, -1, obs.shape[1]), as_t(actions[dfn]).reshape(copies, -1, 5)
    rule = np.stack([rule_attacker(row) for row in obs[att]]).reshape(copies, n_att, 5)
    stop = direction_to_simplex(np.zeros((1, 2)))[0]
    critic, mc = [], []
    for j in range(n_att):
        values = {}
        for name, action in (("rule", rule[:, j]), ("stop", np.tile(stop, (copies, 1)))):
            joint = a_att.clone()
            joint[:, j] = as_t(action)
            with th.no_grad():
                values[name] = model.policy.critic(o_att, joint, o_def, a_def)[:, j].cpu().numpy()
            values[f"mc_{name}"] = _rollout(
                copy.deepcopy(env), policy, obs, actions, att.reshape(copies, n_att)[:, j], action, gamma
            )
        keep = active[:, j]
        critic.append((values["rule"] - values["stop"])[keep])
        mc.append((values["mc_rule"] - values["mc_stop"])[keep])
    critic_gap, mc_gap = np.concatenate(critic), np.concatenate(mc)
    return {
        "critic": float(critic_gap.mean()),
        "mc": float(mc_gap.mean()),
        "mc_se": float(mc_gap.std(ddof=1) / np.sqrt(len(mc_gap))) if len(mc_gap) > 1 else float("nan"),
    }


def _rollout(
    env: Any, policy: Any, obs: np.ndarray, actions: np.ndarray, slots: np.ndarray, first: np.ndarray, gamma: float
) -> np.ndarray:
    """:return: per copy, the discounted return of ``slots`` (one agent per copy) after it takes ``first`` once"""
    joint = actions.copy()
    joint[slots] = first
    returns, discount = np.zeros(len(slots)), 1.0
    done = np.zeros(len(slots), dtype=bool)
    while True:
        obs, rewards, dones, _ = env.step(joint)
        returns += discount * rewards[slots] * ~done
        discount *= gamma
        done |= np.asarray(dones)[slots]
        if done.all():
            break
        joint, _ = policy(obs, None, np.zeros(len(obs), dtype=bool))
    env.close()
    return returns


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--attacker", required=True, help="learned attacker zip (a team run's *_attacker.zip)")
    parser.add_argument("--defender", required=True, help="defender zip or greedy")
    parser.add_argument("--scenario", default=None, help="<N>v<M> (default: from the attacker zip's env id)")
    parser.add_argument("--t0", type=int, nargs="+", default=[3, 12, 25], help="steps of the action-gap measurement")
    parser.add_argument("--copies", type=int, default=64, help="env copies (one episode each)")
    parser.add_argument("--seed", type=int, default=EVAL_SEED)
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    scenario = args.scenario
    if scenario is None:
        from sb3_marl.saving import read_metadata
        from sb3_marl.team_evaluation import scenario_of

        scenario = scenario_of(str((read_metadata(args.attacker) or {}).get("env_id", "")))
    result = diagnose(args.attacker, args.defender, scenario, args.t0, args.copies, args.seed)
    if args.json:
        print(json.dumps(result))
        return
    print(f"attackers {args.attacker}\ndefenders {args.defender}\n")
    print("| steps | active attacker-steps | argmax = stop | mean p(stop) |\n|---|---|---|---|")
    for row in result["stop_profile"]:
        print(
            f"| {row['start']}-{row['start'] + WINDOW - 1} | {row['active']} | {row['stop_argmax']:.1%} "
            f"| {row['p_stop']:.3f} |"
        )
    print(f"\nrule minus stop for one step (gamma {result['gamma']}):\n")
    print("| t0 | active attackers | critic | Monte Carlo (± s.e.) |\n|---|---|---|---|")
    for row in result["gaps"]:
        print(f"| {row['t0']} | {row['active']} | {row['critic']:.3f} | {row['mc']:.3f} ± {row['mc_se']:.3f} |")


if __name__ == "__main__":
    main()
