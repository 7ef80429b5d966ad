"""The parameters of the puff plume (SPEC 2.2): the turbulence levels and the model's settings."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Turbulence:
    """
    :param sigma_w: std of the wind meander (m/s)
    :param sigma_c: puff diffusion (m / sqrt(s))
    :param gamma: growth rate of the puff's squared radius (m^2/s)
    """

    sigma_w: float
    sigma_c: float
    gamma: float


#: SPEC 2.2's three turbulence levels.
TURBULENCE = {
    "low": Turbulence(0.05, 0.02, 0.002),
    "medium": Turbulence(0.15, 0.05, 0.004),
    "high": Turbulence(0.30, 0.10, 0.008),
}


@dataclass(frozen=True)
class PlumeConfig:
    """
    :param release_rate: puffs per second
    :param r0: initial puff radius (m)
    :param max_puffs: puffs alive at most per copy (the oldest go first)
    :param tau_w: correlation time of the meander (s)
    :param sim_dt: substep of the substepped model (s)
    :param decision_dt: time between two decisions (s)
    :param warmup: plume time before the first observation (s)
    :param length: room length along the wind (m)
    :param half_width: half the room width (m)
    :param q: puff mass Q (a.u.)
    :param exact: use the exact one-step update and warm-up where the mean wind is uniform
    :param warmup_chunk: the exact warm-up covers ``warmup`` in updates of this many seconds (the walls and the inlet
        are checked between two updates only; 30 s in one update overfills high-turbulence plumes near the source)
    """

    release_rate: float = 10.0
    r0: float = 0.03
    max_puffs: int = 2000
    tau_w: float = 2.0
    sim_dt: float = 0.05
    decision_dt: float = 0.5
    warmup: float = 30.0
    length: float = 10.0
    half_width: float = 3.0
    q: float = 1.0
    exact: bool = True
    warmup_chunk: float = 2.0

    @property
    def substeps(self) -> int:
        """Substeps per decision."""
        return max(1, round(self.decision_dt / self.sim_dt))
