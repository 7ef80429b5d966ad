"""
The puffs of several rooms in fixed-size arrays: per copy, its live puffs first (oldest first), then the unused slots
at ``FAR`` (radius 1), so that the concentration sums over every slot of every copy without a mask.
"""

from __future__ import annotations

import numpy as np

#: Position of unused puff slots: far enough to add exactly 0 to any concentration.
FAR = 1.0e4


class PuffSlots:
    """
    :param n_copies: number of copies (rooms)
    :param capacity: puffs alive at most per copy (the oldest go first)
    :param length: room length along the wind: the puffs outside ``[0, length]`` leave through the inlet or the outlet
    """

    def __init__(self, n_copies: int, capacity: int, length: float) -> None:
        self.capacity = capacity
        self.length = length
        self.pos = np.full((n_copies, capacity, 2), FAR)
        self.r2 = np.ones((n_copies, capacity))
        self.count = np.zeros(n_copies, dtype=np.int64)

    def _clear(self, copies: np.ndarray | int) -> None:
        """Remove every puff of ``copies``."""
        self.pos[copies] = FAR
        self.r2[copies] = 1.0
        self.count[copies] = 0

    def _append(self, b: int, pos: np.ndarray, r2: np.ndarray) -> None:
        """Add puffs to copy ``b`` after its live ones; beyond ``max_puffs`` the oldest are dropped."""
        cap = self.capacity
        n, k = int(self.count[b]), len(pos)
        if n + k > cap:
            drop = n + k - cap
            if drop >= n:  # even the new ones overflow: keep the newest
                pos, r2 = pos[-cap:], r2[-cap:]
                n, k = 0, len(pos)
            else:
                self.pos[b, : n - drop] = self.pos[b, drop:n].copy()
                self.r2[b, : n - drop] = self.r2[b, drop:n].copy()
                n -= drop
            self.pos[b, n:] = FAR
            self.r2[b, n:] = 1.0
        self.pos[b, n : n + k] = pos
        self.r2[b, n : n + k] = r2
        self.count[b] = n + k

    def _remove_outside(self, rows: np.ndarray) -> None:
        """Remove the puffs of ``rows`` that left through the inlet or the outlet (keeping the order)."""
        length = self.length
        for b in rows.tolist():
            n = int(self.count[b])
            x = self.pos[b, :n, 0]
            out = (x < 0.0) | (x > length)
            if out.any():
                keep = ~out
                m = int(keep.sum())
                self.pos[b, :m] = self.pos[b, :n][keep]
                self.r2[b, :m] = self.r2[b, :n][keep]
                self.pos[b, m:n] = FAR
                self.r2[b, m:n] = 1.0
                self.count[b] = m
