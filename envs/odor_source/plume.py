"""
Farrell-style puff plume (SPEC 2.2, as pompy's ``PlumeModel``), batched in numpy over env copies.

Puffs leave the source as a Poisson process (``release_rate`` per second, radius ``r0``), ride the wind
``w(p, t) = U w_unit(p) + w'(t)`` (potential-flow mean field of ``wind.py`` times the copy's speed ``U``, plus a
spatially uniform Ornstein-Uhlenbeck meander with correlation time ``tau_w`` and std ``sigma_w``), diffuse with
``sigma_c`` and grow as ``r^2 <- r^2 + gamma dt``. The concentration at a point is
``sum_k Q / ((2 pi)^1.5 r_k^3) exp(-|x - p_k|^2 / (2 r_k^2))``.

Two updates, chosen per copy:

- **substeps** (the spec's model, any mean field): ``sim_dt`` Euler substeps; a puff that would enter an obstacle or
  cross a side wall keeps its old position for that substep; a puff leaving through the inlet or the outlet is
  removed. The warm-up runs ``warmup`` seconds of substeps.
- **exact** (uniform mean wind, no obstacles): one update per decision. Over an interval the meander and its
  integral are jointly Gaussian given the start (``wind.ou_transition``), and a puff's own diffusion is Gaussian
  with variance ``sigma_c^2 t``, so the puffs' positions after the interval are drawn from their exact law: the
  release times of the interval split it into segments, the meander is stepped exactly from one release to the
  next, and each puff moves by the integral of the wind from its release (or the interval's start) to the end.
  The warm-up is the same update over ``warmup`` seconds from an empty room and a stationary meander: one call
  instead of 600 substeps. Side walls reflect the puffs (the limit of the substep rule for small steps); a puff is
  removed if it is outside the room at the end of the interval. ``tests/test_odor_source.py`` checks that it
  reproduces the substepped model's detection statistics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

import numpy as np

from envs.odor_source.plume_config import PlumeConfig, Turbulence
from envs.odor_source.puffs import FAR, PuffSlots
from envs.odor_source.wind import Box, MeanWindField, ou_path


def _reflect(y: np.ndarray, half_width: float) -> np.ndarray:
    """Fold ``y`` into ``[-half_width, half_width]`` by reflection at the walls."""
    period = 4 * half_width
    z = np.mod(y + half_width, period)
    return np.where(z > 2 * half_width, period - z, z) - half_width


def inside_boxes(points: np.ndarray, boxes: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """
    :param points: ``(..., 2)``
    :param boxes: ``(K, 4)`` as ``(x_min, x_max, y_min, y_max)``
    :param margin: grow every box by this much
    :return: ``(...)`` whether a point lies inside any (grown) box
    """
    if len(boxes) == 0:
        return np.zeros(points.shape[:-1], dtype=bool)
    x, y = points[..., 0, None], points[..., 1, None]
    inside = (x > boxes[:, 0] - margin) & (x < boxes[:, 1] + margin) & (y > boxes[:, 2] - margin) & (y < boxes[:, 3] + margin)
    return np.asarray(inside.any(axis=-1))


class PuffPlume(PuffSlots):
    """
    Puffs of ``n_copies`` rooms. Per copy: source, wind speed, turbulence, and whether the obstacle layout (and its
    mean field) applies.

    :param config: the model
    :param n_copies: number of copies
    :param obstacles: the obstacle layout of the copies that have one
    """

    def __init__(self, config: PlumeConfig, n_copies: int, obstacles: Sequence[Box] = ()) -> None:
        super().__init__(n_copies, config.max_puffs, config.length)
        self.config = config
        self.n_copies = n_copies
        self.boxes = np.array(obstacles, dtype=np.float64).reshape(-1, 4)
        self.field = MeanWindField(obstacles, config.length, config.half_width)
        # Grid-aligned boxes (the standard layout): one solid-cell lookup per puff instead of a test per box.
        self._in_obstacle: Callable[[np.ndarray], np.ndarray] = (
            self.field.in_solid if self.field.aligned_with(self.boxes) else partial(inside_boxes, boxes=self.boxes)
        )
        self.meander = np.zeros((n_copies, 2))
        self.source = np.zeros((n_copies, 2))
        self.speed = np.full(n_copies, 0.5)
        self.sigma_w = np.zeros(n_copies)
        self.sigma_c = np.zeros(n_copies)
        self.gamma = np.zeros(n_copies)
        self.obstructed = np.zeros(n_copies, dtype=bool)

    # ------------------------------------------------------------------------------------------ conditions
    def set_condition(
        self, copies: np.ndarray, speed: np.ndarray, turbulence: Sequence[Turbulence], obstructed: np.ndarray
    ) -> None:
        """
        :param copies: copy indices
        :param speed: mean wind speed ``U`` of each (m/s)
        :param turbulence: turbulence of each
        :param obstructed: whether each has the obstacle layout
        """
        self.speed[copies] = speed
        self.sigma_w[copies] = [t.sigma_w for t in turbulence]
        self.sigma_c[copies] = [t.sigma_c for t in turbulence]
        self.gamma[copies] = [t.gamma for t in turbulence]
        self.obstructed[copies] = obstructed

    def _exact_rows(self, copies: np.ndarray) -> np.ndarray:
        """Which of ``copies`` use the exact update."""
        if not self.config.exact:
            return np.zeros(len(copies), dtype=bool)
        return ~self.obstructed[copies] | (len(self.boxes) == 0)

    # ----------------------------------------------------------------------------------------------- wind
    def mean_wind(self, points: np.ndarray) -> np.ndarray:
        """:param points: ``(n_copies, M, 2)``; :return: ``(n_copies, M, 2)`` mean wind (no meander)"""
        out = np.zeros(points.shape)
        out[..., 0] = 1.0
        rows = np.flatnonzero(self.obstructed) if len(self.boxes) else np.zeros(0, dtype=np.int64)
        if len(rows):
            out[rows] = self.field(points[rows])
        return out * self.speed[:, None, None]

    def wind(self, points: np.ndarray) -> np.ndarray:
        """:param points: ``(n_copies, M, 2)``; :return: ``(n_copies, M, 2)`` wind, mean plus meander"""
        return self.mean_wind(points) + self.meander[:, None, :]

    # -------------------------------------------------------------------------------------- concentration
    def concentration(self, points: np.ndarray) -> np.ndarray:
        """:param points: ``(n_copies, M, 2)``; :return: ``(n_copies, M)`` concentration (a.u.)"""
        n = int(self.count.max()) if self.n_copies else 0
        if n == 0:
            return np.zeros(points.shape[:2])
        return self._concentration(points, self.pos[:, :n], self.r2[:, :n])

    def _concentration(self, points: np.ndarray, pos: np.ndarray, r2: np.ndarray) -> np.ndarray:
        dx = points[:, :, None, 0] - pos[:, None, :, 0]
        dy = points[:, :, None, 1] - pos[:, None, :, 1]
        r2b = r2[:, None, :]
        amplitude = self.config.q / ((2 * np.pi) ** 1.5 * r2b * np.sqrt(r2b))
        return (amplitude * np.exp(-(dx * dx + dy * dy) / (2 * r2b))).sum(axis=-1)

    def concentration_of(self, copy: int, points: np.ndarray) -> np.ndarray:
        """:param copy: one copy; :param points: ``(M, 2)``; :return: ``(M,)`` its concentration (for rendering)"""
        n = int(self.count[copy])
        if n == 0:
            return np.zeros(len(points))
        out = np.zeros(len(points))
        for start in range(0, len(points), 2048):  # bounded memory for big grids
            chunk = points[start : start + 2048]
            out[start : start + 2048] = self._concentration(
                chunk[None], self.pos[copy : copy + 1, :n], self.r2[copy : copy + 1, :n]
            )[0]
        return out

    # ---------------------------------------------------------------------------------------- reset, step
    def reset(self, copies: np.ndarray, sources: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """
        Empty the rooms of ``copies``, put their sources, draw a stationary meander and warm the plumes up.

        :param copies: copy indices
        :param sources: ``(len(copies), 2)`` source positions
        :param rngs: one generator per copy index (indexed by copy)
        """
        copies = np.asarray(copies, dtype=np.int64)
        self.source[copies] = sources
        self._clear(copies)
        for b in copies.tolist():
            self.meander[b] = rngs[b].standard_normal(2) * self.sigma_w[b]
        exact = self._exact_rows(copies)
        if exact.any():
            rows, remaining = copies[exact], self.config.warmup
            while remaining > 1e-9:
                chunk = min(self.config.warmup_chunk, remaining)
                self._exact(rows, chunk, rngs)
                remaining -= chunk
        rest = copies[~exact]
        if len(rest):
            chunk = max(1, round(1.0 / self.config.sim_dt))  # one second of substeps per call: bounded memory
            remaining = max(0, round(self.config.warmup / self.config.sim_dt))
            while remaining > 0:
                self._substeps(rest, min(chunk, remaining), rngs)
                remaining -= chunk

    def advance(self, rngs: list[np.random.Generator]) -> None:
        """Advance every copy by one decision interval."""
        copies = np.arange(self.n_copies)
        exact = self._exact_rows(copies)
        if exact.any():
            self._exact(copies[exact], self.config.decision_dt, rngs)
        if not exact.all():
            self._substeps(copies[~exact], self.config.substeps, rngs)

    def advance_substeps(self, rngs: list[np.random.Generator], n_substeps: int | None = None) -> None:
        """Advance every copy with the substepped model (the reference the exact update is tested against)."""
        self._substeps(np.arange(self.n_copies), n_substeps or self.config.substeps, rngs)

    def warm_up_substeps(self, copies: np.ndarray, sources: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """:meth:`reset` with the substepped warm-up for every copy (the reference of the closed-form one)."""
        copies = np.asarray(copies, dtype=np.int64)
        self.source[copies] = sources
        self._clear(copies)
        for b in copies.tolist():
            self.meander[b] = rngs[b].standard_normal(2) * self.sigma_w[b]
        for _ in range(round(self.config.warmup / self.config.sim_dt / self.config.substeps)):
            self._substeps(copies, self.config.substeps, rngs)

    # --------------------------------------------------------------------------------------------- exact
    def _exact(self, rows: np.ndarray, duration: float, rngs: list[np.random.Generator]) -> None:
        """The exact update of ``rows`` (uniform mean wind) over ``duration`` seconds."""
        c = self.config
        n_old = self.count[rows]
        releases: list[np.ndarray] = []
        seg_noise: list[np.ndarray] = []
        puff_noise: list[np.ndarray] = []
        for b, n in zip(rows.tolist(), n_old.tolist(), strict=True):
            rng = rngs[b]
            k = int(rng.poisson(c.release_rate * duration))
            releases.append(np.sort(rng.uniform(0.0, duration, size=k)))
            seg_noise.append(rng.standard_normal((k + 1, 2, 2)))
            puff_noise.append(rng.standard_normal((n + k, 2)))
        n_new = np.array([len(r) for r in releases], dtype=np.int64)
        n_rows, n_seg = len(rows), int(n_new.max()) + 1
        # Segments of each row (release times split the interval), padded at the front with empty ones so that
        # every row's last segment is the last: row i's real segments are ``first_i .. n_seg - 1``.
        lengths = np.zeros((n_rows, n_seg))
        noise = np.zeros((n_rows, n_seg, 2, 2))
        firsts = n_seg - n_new - 1
        for i, (times, z) in enumerate(zip(releases, seg_noise, strict=True)):
            lengths[i, firsts[i] :] = np.diff(np.concatenate([[0.0], times, [duration]]))
            noise[i, firsts[i] :] = z
        w, integrals = ou_path(self.meander[rows], lengths, c.tau_w, self.sigma_w[rows], noise)
        self.meander[rows] = w
        # Meander displacement from the start of segment s to the end of the interval.
        tail = np.cumsum(integrals[:, ::-1], axis=1)[:, ::-1]
        speed, sigma_c, gamma = self.speed[rows], self.sigma_c[rows], self.gamma[rows]
        for i, b in enumerate(rows.tolist()):
            n, k, first = int(n_old[i]), int(n_new[i]), int(firsts[i])
            xi = puff_noise[i]
            old = self.pos[b, :n]
            old[:, 0] += speed[i] * duration
            old += tail[i, first] + sigma_c[i] * np.sqrt(duration) * xi[:n]
            self.r2[b, :n] += gamma[i] * duration
            if k:
                ages = duration - releases[i]
                new = np.empty((k, 2))
                new[:] = self.source[b] + tail[i, first + 1 : first + 1 + k]
                new[:, 0] += speed[i] * ages
                new += sigma_c[i] * np.sqrt(ages)[:, None] * xi[n:]
                self._append(b, new, c.r0**2 + gamma[i] * ages)
            live = self.pos[b, : self.count[b]]
            live[:, 1] = _reflect(live[:, 1], c.half_width)
        self._remove_outside(rows)

    # ------------------------------------------------------------------------------------------ substeps
    def _substeps(self, rows: np.ndarray, n_sub: int, rngs: list[np.random.Generator]) -> None:
        """``n_sub`` substeps of ``rows`` (any mean field): release, move, block, remove, grow, meander."""
        c = self.config
        dt = c.sim_dt
        births: list[np.ndarray] = []
        noises: list[np.ndarray] = []
        ou_noise = np.zeros((len(rows), n_sub, 2))
        for i, b in enumerate(rows.tolist()):
            rng = rngs[b]
            counts = rng.poisson(c.release_rate * dt, size=n_sub)
            births.append(np.repeat(np.arange(n_sub), counts))
            ou_noise[i] = rng.standard_normal((n_sub, 2))
            noises.append(rng.standard_normal((n_sub, int(self.count[b]) + int(counts.sum()), 2)))
        totals = np.array([int(self.count[b]) + len(born) for b, born in zip(rows.tolist(), births, strict=True)])
        width = int(totals.max()) if len(rows) else 0
        if width == 0:
            self._step_meander(rows, n_sub, ou_noise)
            return
        pos = np.full((len(rows), width, 2), FAR)
        r2 = np.ones((len(rows), width))
        born = np.full((len(rows), width), n_sub + 1)  # padding is never born
        xi = np.zeros((n_sub, len(rows), width, 2))  # substep-major: each substep reads one contiguous block
        for i, b in enumerate(rows.tolist()):
            n = int(self.count[b])
            pos[i, :n], r2[i, :n], born[i, :n] = self.pos[b, :n], self.r2[b, :n], -1
            pos[i, n : totals[i]] = self.source[b]
            r2[i, n : totals[i]] = c.r0**2
            born[i, n : totals[i]] = births[i]
            xi[:, i, : totals[i]] = noises[i]
        alive = born <= n_sub
        speed, sigma_c, gamma = self.speed[rows], self.sigma_c[rows], self.gamma[rows]
        obstructed = self.obstructed[rows] & (len(self.boxes) > 0)
        sigma_w = self.sigma_w[rows]
        a = np.exp(-dt / c.tau_w)
        kick = sigma_w * np.sqrt(1 - a * a)
        w_prime = self.meander[rows]
        every, some = bool(obstructed.all()), bool(obstructed.any())  # every: no masked copies of the puff arrays
        for s in range(n_sub):
            active = alive & (born <= s)
            if every:
                wind = self.field(pos)
            else:
                wind = np.zeros_like(pos)
                wind[..., 0] = 1.0
                if some:
                    wind[obstructed] = self.field(pos[obstructed])
            wind = wind * speed[:, None, None] + w_prime[:, None, :]
            new = pos + wind * dt + (sigma_c * np.sqrt(dt))[:, None, None] * xi[s]
            blocked = np.abs(new[..., 1]) > c.half_width
            if every:
                blocked |= self._in_obstacle(new)
            elif some:
                blocked[obstructed] |= self._in_obstacle(new[obstructed])
            move = active & ~blocked
            np.copyto(pos, new, where=move[..., None])
            r2 += np.where(active, gamma[:, None] * dt, 0.0)
            alive &= ~(active & ((pos[..., 0] < 0.0) | (pos[..., 0] > c.length)))
            w_prime = a * w_prime + kick[:, None] * ou_noise[:, s]
        self.meander[rows] = w_prime
        for i, b in enumerate(rows.tolist()):
            keep = alive[i]
            self._clear(b)
            self._append(b, pos[i][keep], r2[i][keep])

    def _step_meander(self, rows: np.ndarray, n_sub: int, ou_noise: np.ndarray) -> None:
        a = np.exp(-self.config.sim_dt / self.config.tau_w)
        kick = self.sigma_w[rows] * np.sqrt(1 - a * a)
        w = self.meander[rows]
        for s in range(n_sub):
            w = a * w + kick[:, None] * ou_noise[:, s]
        self.meander[rows] = w
