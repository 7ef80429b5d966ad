"""Where the attackers and defenders start: rejection sampling in the square field, copy by copy."""

from __future__ import annotations

import numpy as np

from envs.defense_attack.config import DefenseAttackConfig


def _first_accepted(candidates: np.ndarray, accepted: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the first ``count`` accepted candidates (in draw order) and whether the row had enough."""
    order = np.argsort(~accepted, axis=1, kind="stable")[:, :count]
    return np.take_along_axis(candidates, order[..., None], axis=1), accepted.sum(axis=1) >= count


def spawn(rngs: list[np.random.Generator], c: DefenseAttackConfig) -> tuple[np.ndarray, np.ndarray]:
    """
    Starts of several copies: attackers uniform in the field with ``|p| > attacker_spawn_min``, defenders uniform
    with ``|p| < defender_spawn_max``, by rejection sampling in the square. Each copy draws one block of candidates
    from its own generator; a copy short of either team (rare) draws more blocks, so the draws of a copy never depend
    on the other copies.

    :param rngs: one generator per copy to start
    :param c: the game
    :return: attacker positions ``(len(rngs), N, 2)`` and defender positions ``(len(rngs), M, 2)``
    """
    n, m, size = c.n_attackers, c.n_defenders, c.field_size
    block = 8 * (n + m)
    candidates = np.stack([rng.uniform(-size, size, size=(block, 2)) for rng in rngs])
    radius = np.sqrt(np.einsum("bki,bki->bk", candidates, candidates))
    attackers, enough_a = _first_accepted(candidates, radius > c.attacker_spawn_min, n)
    defenders, enough_d = _first_accepted(candidates, radius < c.defender_spawn_max, m)
    for b in np.flatnonzero(~(enough_a & enough_d)):
        pool = candidates[b]
        while (np.linalg.norm(pool, axis=1) > c.attacker_spawn_min).sum() < n or (
            np.linalg.norm(pool, axis=1) < c.defender_spawn_max
        ).sum() < m:
            pool = np.concatenate([pool, rngs[b].uniform(-size, size, size=(block, 2))])
        norms = np.linalg.norm(pool, axis=1)
        attackers[b] = pool[norms > c.attacker_spawn_min][:n]
        defenders[b] = pool[norms < c.defender_spawn_max][:m]
    return attackers, defenders
