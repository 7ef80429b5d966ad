"""
torch's intra-op threads for MADDPG's gradient passes, with the numbers of one thread.

On more threads, torch and MKL split most operations over the output elements, each computed exactly as on one
thread: products with many output rows (MKL splits the rows or columns, not the dot products), elementwise operations
and reductions over one dimension. Two kinds get other bits: products with few output rows (5 to 11 rows on this
MKL build: MKL's two-thread kernels for such shapes add in another order) and reductions of a whole tensor of more
elements than torch's grain size (the partial sums are split). :class:`~sb3_marl.maddpg.fused_step.FusedStep` runs
those two on one thread (:func:`serial_if`), so a step on several threads learns the one-thread parameters, bit for
bit (``tests/test_maddpg_threads.py``).

More threads pay only while no other process needs the cores: torch's OpenMP threads wait for each other at every
operation, so a thread that has to wait for a core stalls the step (on the 2-core machine, with other runs going,
two threads made the learner more than 10 times slower).
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from typing import Any

import torch as th

#: torch's ``at::internal::GRAIN_SIZE``: reductions of more elements may be split over threads
GRAIN_SIZE = 32768
#: products of fewer output rows run on one thread (the smallest row count seen to change bits is 5)
MIN_PARALLEL_ROWS = 12


class IntraOpThreads:
    """
    ``with IntraOpThreads(n):`` torch runs ``n`` intra-op threads inside the block, its setting before after it.

    :param n: threads
    """

    __slots__ = ("before", "n")

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"learner_threads={n!r}: use 1 (one thread) or more (torch's intra-op threads of the step)")
        self.n = n
        self.before = 0

    def __enter__(self) -> None:
        self.before = th.get_num_threads()
        if self.before != self.n:
            th.set_num_threads(self.n)

    def __exit__(self, *exc: Any) -> None:
        if self.before != self.n:
            th.set_num_threads(self.before)


def serial_if(condition: bool) -> AbstractContextManager[None]:
    """:return: a context that runs its block on one thread if ``condition`` (else leaves the setting)"""
    return IntraOpThreads(1) if condition else nullcontext()


def serial_product(rows: int) -> AbstractContextManager[None]:
    """:return: the context of a product of ``rows`` output rows (one thread below :data:`MIN_PARALLEL_ROWS`)"""
    return serial_if(rows < MIN_PARALLEL_ROWS)


def serial_reduction(numel: int) -> AbstractContextManager[None]:
    """:return: the context of a whole-tensor reduction of ``numel`` elements (one thread above :data:`GRAIN_SIZE`)"""
    return serial_if(numel > GRAIN_SIZE)
