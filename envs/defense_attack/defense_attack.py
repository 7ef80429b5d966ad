"""
# Defense and attack

| Import | `from envs import defense_attack_v0` or `pettingzoo.make("parallel", "DefenseAttack-5v3-v0")` |
|---|---|
| Agents | `defender_0..M-1`; with `attacker_policy="learned"` also `attacker_0..N-1` (listed first) |
| Action space | `Box(0, 1, (5,))` in the order `[left, right, up, down, stop]` (eq. 4), or `Discrete(5)` |
| Observation space | `Box(-inf, inf, (4 (N + M),))` (plus t / T with `time_in_obs`) |
| Parallel API | yes |

Seed 002 (Huang et al.): N attackers start beyond 0.9 from a zone of radius 0.1 at the origin and head for it; M
defenders start within 0.4 and try to capture them first. An attacker that hits the zone (centre distance <= 0.18)
or is captured (a defender within 0.16), hits checked first, stops: it is frozen where it is, stays in every
observation and in eq. (8), and cannot be captured again. Rule attackers fly straight at the zone at 0.4 per
second; defenders (and learned attackers) are MPE particles: force `((right - left), (up - down)) * alpha`
(eq. 5), damping 0.25, speed caps 1.0 / 0.4, dt 0.1, walls at the field's edge.

**Observation** (Appendix A): own `[x, y, vx, vy]`, then for every attacker (a defender's view) or every other
attacker (an attacker's view) `[x_self - x_l, y_self - y_l, vx_l, vy_l]`, then the same for the defenders (other
defenders in a defender's view), peers in index order.

**Reward**: attacker `-|p|` (eq. 6); defender `lam * sum_i |p_at,i| + (1 - lam) * (-|p_at,l - p_df,j|)` with `l`
the nearest (active) attacker (eqs. 7-10), plus `event_bonus` per capture minus per hit (default 0).

**Termination vs truncation**: truncation at `max_cycles` (40); termination only with
`terminate_when_all_stopped=True`, once every attacker has stopped.

**Infos**: `hit`, `captured` (attackers so far) and `active` masks, the hit count `H`; at the end of an episode
`metrics` with the episode terms of MHR, MSR and MAR (eqs. 26-29), defender-only and attacker-only MAR, captures
and capture steps.

**State**: not provided. **Versions**: v0, the paper's game with SPEC 3.2's choices.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from envs.core.batched_env import BatchedParallelEnv
from envs.defense_attack.config import DefenseAttackConfig
from envs.defense_attack.policies import REFERENCE_POLICIES
from envs.defense_attack.scenario import DefenseAttackCore

#: Constructor keywords of the game (everything but ``render_mode``).
CONFIG_KEYS = tuple(f.name for f in fields(DefenseAttackConfig) if f.init)


class DefenseAttackEnv(BatchedParallelEnv):
    """
    PettingZoo ParallelEnv of one copy of the game; every keyword is a ``DefenseAttackConfig`` field.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param kwargs: ``DefenseAttackConfig`` fields (n_attackers, n_defenders, attacker_policy, lam, ...)
    """

    metadata = {
        "name": "defense_attack_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    config_class = DefenseAttackConfig
    core_class = DefenseAttackCore

    #: Scripted policies by name (``python -m sb3_marl.evaluate --policy greedy``), see ``policies.py``.
    reference_policies = REFERENCE_POLICIES

    @staticmethod
    def make_renderer(config: DefenseAttackConfig, render_mode: str) -> Any:
        """:return: a renderer drawing one copy of a core (pygame, imported here)"""
        from envs.defense_attack.rendering import DefenseAttackRenderer

        return DefenseAttackRenderer(config, render_mode)


def parallel_env(**kwargs: Any) -> DefenseAttackEnv:
    """:return: the ParallelEnv"""
    return DefenseAttackEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """:return: the AEC version"""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """:return: the AEC version with PettingZoo's order enforcing"""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
