"""
The defense-and-attack game of seed 002 (Huang et al.), batched in numpy over env copies.

One ``DefenseAttackCore`` steps ``n_copies`` games at once; the PettingZoo env runs one copy, the native VecEnv many.
Every copy draws its random numbers from its own generator, so both give identical games for identical seeds.
Equation numbers refer to the paper; [C] choices are SPEC 3.2's, each a field of ``DefenseAttackConfig``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.core.actions import discrete_to_simplex, simplex_to_force
from envs.core.physics import clamp_to_walls
from envs.defense_attack.config import DefenseAttackConfig
from envs.defense_attack.spawning import spawn


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (``np.linalg.norm`` costs more per call on small arrays)."""
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _pair_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|a_i - b_j|`` for every pair: ``(B, I, 2)``, ``(B, J, 2)`` -> ``(B, I, J)`` (per coordinate: numpy broadcasts
    two small trailing axes slowly)."""
    dx = a[:, :, None, 0] - b[:, None, :, 0]
    dy = a[:, :, None, 1] - b[:, None, :, 1]
    return np.sqrt(dx * dx + dy * dy)


def _observation_matrix(n: int, m: int, learned_attackers: bool) -> np.ndarray:
    """
    The fixed linear map from a copy's state ``[x, y, vx, vy]`` of every entity (attackers ``0..n-1`` then
    defenders ``n..n+m-1``, shape ``4 (n + m)``) to every agent's observation (Appendix A): own ``[x, y, vx, vy]``,
    then ``[x_self - x_l, y_self - y_l, vx_l, vy_l]`` for the peers it lists: an attacker the other attackers then the
    defenders, a defender the attackers then the other defenders, in index order. One matrix product then builds
    all observations of all copies.

    :return: ``(4 (n + m), n_agents * 4 (n + m))``
    """
    selves = (list(range(n)) if learned_attackers else []) + list(range(n, n + m))
    attackers, defenders = list(range(n)), list(range(n, n + m))
    width = 4 * (n + m)
    matrix = np.zeros((width, len(selves) * width))
    for k, me in enumerate(selves):
        peers = [a for a in attackers if a != me] + defenders if me < n else attackers + [d for d in defenders if d != me]
        column = k * width
        for feature in range(4):  # own x, y, vx, vy
            matrix[4 * me + feature, column + feature] = 1.0
        for slot, peer in enumerate(peers):
            base = column + 4 + 4 * slot
            for axis in range(2):
                matrix[4 * me + axis, base + axis] += 1.0  # x_self - x_l
                matrix[4 * peer + axis, base + axis] -= 1.0
                matrix[4 * peer + 2 + axis, base + 2 + axis] = 1.0  # v_l
    return matrix


class DefenseAttackCore:
    """
    ``n_copies`` games stepped together.

    :param config: the game
    :param n_copies: number of copies
    """

    def __init__(self, config: DefenseAttackConfig, n_copies: int = 1) -> None:
        self.config = config
        self.n_copies = n_copies
        n, m = config.n_attackers, config.n_defenders
        self.learned_attackers = config.attacker_policy == "learned"
        self.n_agents = m + (n if self.learned_attackers else 0)
        self._obs_matrix = _observation_matrix(n, m, self.learned_attackers)
        self._infos: list[dict[str, Any]] = []
        self._infos_stale = np.ones(n_copies, dtype=bool)
        self.att_pos = np.zeros((n_copies, n, 2))
        self.att_vel = np.zeros((n_copies, n, 2))
        self.def_pos = np.zeros((n_copies, m, 2))
        self.def_vel = np.zeros((n_copies, m, 2))
        self.stopped = np.zeros((n_copies, n), dtype=bool)
        self.hit = np.zeros((n_copies, n), dtype=bool)
        self.captured = np.zeros((n_copies, n), dtype=bool)
        self.event_step = np.full((n_copies, n), -1, dtype=np.int64)
        self.captures_by = np.zeros((n_copies, m), dtype=np.int64)
        self.t = np.zeros(n_copies, dtype=np.int64)
        # Episode sums for the metrics (eq. 29 and the lambda diagnosis of SPEC 3.6).
        self.sum_team = np.zeros(n_copies)
        self.sum_own = np.zeros(n_copies)
        self.sum_bonus = np.zeros(n_copies)
        self.sum_attackers = np.zeros(n_copies)

    # ------------------------------------------------------------------------------------------------ reset
    def reset(self, copies: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """
        Start new episodes: attackers uniform in the field beyond ``attacker_spawn_min``, defenders within
        ``defender_spawn_max`` (rejection sampling, each copy with its own generator), all at rest.

        :param copies: indices of the copies to reset
        :param rngs: one generator per copy index (indexed by copy)
        """
        self.att_pos[copies], self.def_pos[copies] = spawn([rngs[b] for b in copies], self.config)
        self.att_vel[copies] = 0.0
        self.def_vel[copies] = 0.0
        for array in (self.stopped, self.hit, self.captured):
            array[copies] = False
        self.event_step[copies] = -1
        self.captures_by[copies] = 0
        self._infos_stale[copies] = True
        self.t[copies] = 0
        for sums in (self.sum_team, self.sum_own, self.sum_bonus, self.sum_attackers):
            sums[copies] = 0.0

    # ------------------------------------------------------------------------------------------------- step
    def _as_simplex(self, actions: np.ndarray) -> np.ndarray:
        if self.config.action_type == "discrete":
            return discrete_to_simplex(actions)
        return np.asarray(actions, dtype=np.float64)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        One step of every copy (SPEC 3.3): forces, integration, walls, events (hit before capture), rewards.

        :param actions: ``(n_copies, n_agents, 5)`` simplex actions or ``(n_copies, n_agents)`` discrete ones,
            agents in ``config.agents`` order
        :return: rewards ``(n_copies, n_agents)``, terminated ``(n_copies,)``, truncated ``(n_copies,)``
        """
        c = self.config
        simplex = self._as_simplex(actions)
        n_att = c.n_attackers if self.learned_attackers else 0
        active = ~self.stopped
        dist_before = _norm(self.att_pos)
        # Defenders: eq. (5) force, MPE integration (damping, v += F dt, speed cap, p += v dt).
        c.physics.integrate(self.def_pos, self.def_vel, simplex_to_force(simplex[:, n_att:], c.alpha), c.defender_max_speed)
        if self.learned_attackers:
            force = simplex_to_force(simplex[:, :n_att], c.alpha) * active[..., None]
            c.physics.integrate(self.att_pos, self.att_vel, force, c.attacker_max_speed)
        else:  # rule attackers: straight at the zone at full speed, kinematic
            norm = _norm(self.att_pos)[..., None]
            self.att_vel[:] = -self.att_pos / np.maximum(norm, 1e-12) * c.attacker_max_speed * active[..., None]
            self.att_pos += self.att_vel * c.dt
        bound = c.field_size - c.agent_radius
        clamp_to_walls(self.def_pos, self.def_vel, bound)
        clamp_to_walls(self.att_pos, self.att_vel, bound)
        self.t += 1
        dist_center = _norm(self.att_pos)  # stopped attackers at their final position (eq. 8)
        dist_pair = _pair_distances(self.def_pos, self.att_pos)  # (B, M, N)
        hit_now, captured_now = self._events(active, dist_center, dist_pair)
        rewards = self._rewards(dist_center, dist_pair, hit_now, captured_now, dist_before)
        terminated: np.ndarray = (
            np.asarray(self.stopped.all(axis=1)) if c.terminate_when_all_stopped else np.zeros(self.n_copies, dtype=bool)
        )
        truncated: np.ndarray = (self.t >= c.max_cycles) & ~terminated
        return rewards, terminated, truncated

    def _events(self, active: np.ndarray, dist_center: np.ndarray, dist_pair: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hits first, then captures of the attackers still active (SPEC B3); stopped attackers freeze."""
        c = self.config
        hit_now = active & (dist_center <= c.hit_distance)
        captured_now = active & ~hit_now & (dist_pair.min(axis=1) <= c.capture_distance)
        if captured_now.any():
            b, i = np.nonzero(captured_now)
            np.add.at(self.captures_by, (b, dist_pair[b, :, i].argmin(axis=1)), 1)
        events = hit_now | captured_now
        if events.any():
            self.hit |= hit_now
            self.captured |= captured_now
            self.stopped |= events
            self.att_vel[events] = 0.0
            self.event_step[events] = np.broadcast_to(self.t[:, None], events.shape)[events]
            self._infos_stale |= events.any(axis=1)
        return hit_now, captured_now

    def _rewards(
        self,
        dist_center: np.ndarray,
        dist_pair: np.ndarray,
        hit_now: np.ndarray,
        captured_now: np.ndarray,
        dist_before: np.ndarray,
    ) -> np.ndarray:
        """Eqs. (6)-(10) with lambda, plus the optional event bonus and attacker shaping."""
        c = self.config
        attacker_rewards = -dist_center  # eq. (6)
        team = dist_center.sum(axis=1)  # eq. (8)
        if c.nearest_over == "active":  # [C B8]: argmin over active attackers, all of them if none is active
            nearest = (dist_pair + self._stopped_penalty()[:, None, :]).min(axis=2)
            none_active = np.isinf(nearest[:, 0])
            if none_active.any():
                nearest[none_active] = dist_pair[none_active].min(axis=2)
        else:
            nearest = dist_pair.min(axis=2)
        own = -nearest  # eqs. (9)-(10)
        defender_rewards = c.lam * team[:, None] + (1.0 - c.lam) * own  # eq. (7)
        if c.event_bonus:
            bonus = c.event_bonus * (captured_now.sum(axis=1) - hit_now.sum(axis=1))
            defender_rewards += bonus[:, None]
            self.sum_bonus += bonus * c.n_defenders
        self.sum_team += team
        self.sum_own += own.sum(axis=1)
        self.sum_attackers += attacker_rewards.sum(axis=1)
        if self.learned_attackers:
            if c.attacker_shaping_gamma:  # not in MAR_attackers either
                g = c.attacker_shaping_gamma
                # eq. (6) + g Phi(s') - Phi(s), Phi = -|p| / (1 - g): -|p'| - g |p'| / (1 - g) + |p| / (1 - g)
                attacker_rewards = (dist_before - dist_center) / (1.0 - g)
            if c.attacker_event_bonus:  # not in MAR_attackers: eq. (6) stays the reported reward
                attacker_rewards = attacker_rewards + c.attacker_event_bonus * (hit_now.astype(float) - captured_now)
            return np.concatenate([attacker_rewards, defender_rewards], axis=1).astype(np.float32)
        return defender_rewards.astype(np.float32)

    def _stopped_penalty(self) -> np.ndarray:
        """``+inf`` for stopped attackers, 0 for active ones (adding it leaves only active attackers in a min)."""
        return np.where(self.stopped, np.inf, 0.0)

    # ----------------------------------------------------------------------------------------- observations
    def observations(self) -> np.ndarray:
        """:return: ``(n_copies, n_agents, obs_dim)`` float32, Appendix A order, agents in ``config.agents`` order"""
        state = np.concatenate(
            [np.concatenate([self.att_pos, self.att_vel], axis=-1), np.concatenate([self.def_pos, self.def_vel], axis=-1)],
            axis=1,
        ).reshape(self.n_copies, -1)
        obs = (state @ self._obs_matrix).reshape(self.n_copies, self.n_agents, -1)
        c = self.config
        if c.attacker_order == "threat" or c.status_in_obs:
            obs = self._reorder_attackers(obs)
        if self.config.time_in_obs:
            time = np.broadcast_to((self.t / self.config.max_cycles)[:, None, None], (self.n_copies, self.n_agents, 1))
            obs = np.concatenate([obs, time], axis=-1)
        return obs.astype(np.float32)

    def _reorder_attackers(self, obs: np.ndarray) -> np.ndarray:
        """Apply ``attacker_order`` to the defenders' attacker blocks and append the ``status_in_obs`` flags."""
        c = self.config
        n, n_att = c.n_attackers, (c.n_attackers if self.learned_attackers else 0)
        active = ~self.stopped
        if c.attacker_order == "threat":
            urgency = _norm(self.att_pos) + np.where(active, 0.0, 1e3)  # stopped attackers sort last
            order = np.argsort(urgency, axis=1, kind="stable")  # (B, N)
            defenders = obs[:, n_att:, 4 : 4 + 4 * n].reshape(self.n_copies, -1, n, 4)
            index = np.broadcast_to(order[:, None, :, None], defenders.shape)
            obs[:, n_att:, 4 : 4 + 4 * n] = np.take_along_axis(defenders, index, axis=2).reshape(self.n_copies, -1, 4 * n)
        else:
            order = np.broadcast_to(np.arange(n), (self.n_copies, n))
        if not c.status_in_obs:
            return obs
        flags = np.empty((self.n_copies, self.n_agents, n))
        flags[:, :n_att] = active[:, None, :]  # learned attackers: index order
        flags[:, n_att:] = np.take_along_axis(active, order, axis=1)[:, None, :]
        return np.concatenate([obs, flags], axis=-1)

    # ---------------------------------------------------------------------------------------- infos, metrics
    def copy_infos(self) -> list[dict[str, Any]]:
        """:return: per copy, the attackers that ``hit`` / were ``captured`` so far and are ``active`` (lists of bools), the
        hit count ``H``, and ``agent_active``: one flag per agent of the env (``config.agents`` order; defenders are
        always active), read by replay buffers that leave out the agents whose actions no longer matter"""
        # The masks change only at events and resets: rebuild just those copies' dicts (never mutated afterwards).
        stale = np.flatnonzero(self._infos_stale)
        if len(stale) == self.n_copies:
            columns = (self.hit.tolist(), self.captured.tolist(), (~self.stopped).tolist(), self.hit.sum(axis=1).tolist())
            self._infos = [self._copy_info(h, c, a, k) for h, c, a, k in zip(*columns, strict=True)]
        elif len(stale):
            hit = self.hit[stale]
            columns = (hit.tolist(), self.captured[stale].tolist(), (~self.stopped[stale]).tolist(), hit.sum(axis=1).tolist())
            for b, h, c, a, k in zip(stale.tolist(), *columns, strict=True):
                self._infos[b] = self._copy_info(h, c, a, k)
        self._infos_stale[:] = False
        return list(self._infos)

    def _copy_info(self, hit: list[bool], captured: list[bool], active: list[bool], hits: int) -> dict[str, Any]:
        agents = (active if self.learned_attackers else []) + [True] * self.config.n_defenders
        return {"hit": hit, "captured": captured, "active": active, "H": hits, "agent_active": agents}

    def metrics(self, copies: np.ndarray) -> list[dict[str, Any]]:
        """
        End-of-episode metrics (SPEC 3.6): per-episode terms of MHR (eq. 26), MSR (eqs. 27-28) and MAR (eq. 29,
        summed over the trained agents, always with the paper's unshaped rewards), defender-only and attacker-only
        sums, the event bonus paid (``MAR_bonus``), capture counts and times, and the defenders' MAR recomputed for
        lambda in {0.5, 0.6, 0.7}.

        :param copies: indices of the copies whose episode ended
        :return: one dict per copy (numbers, plus the list ``capture_steps``)
        """
        c = self.config
        hits = self.hit[copies].sum(axis=1)
        captures = self.captured[copies].sum(axis=1)
        team, own, bonus = self.sum_team[copies], self.sum_own[copies], self.sum_bonus[copies]
        # The MAR terms are the paper's (unshaped) rewards; the event bonus is reported apart as MAR_bonus.
        by_lambda = {lam: lam * c.n_defenders * team + (1 - lam) * own for lam in (0.5, 0.6, 0.7)}
        defenders = c.lam * c.n_defenders * team + (1 - c.lam) * own
        attackers = self.sum_attackers[copies]
        total = defenders + attackers if self.learned_attackers else defenders
        columns = {
            "MHR": (hits / c.n_attackers).tolist(),
            "MSR": (hits > 0).astype(float).tolist(),
            "MAR": total.tolist(),
            "MAR_defenders": defenders.tolist(),
            "MAR_attackers": attackers.tolist(),
            "MAR_bonus": bonus.tolist(),
            "hits": hits.tolist(),
            "captures": captures.tolist(),
            **{f"MAR_defenders_lam{lam}": values.tolist() for lam, values in by_lambda.items()},
        }
        out = [dict(zip(columns, row, strict=True)) for row in zip(*columns.values(), strict=True)]
        steps, caught = self.event_step[copies], self.captured[copies]
        for k, metrics in enumerate(out):
            if metrics["captures"]:
                metrics["capture_steps"] = steps[k][caught[k]].tolist()
                metrics["mean_capture_step"] = sum(metrics["capture_steps"]) / metrics["captures"]
            else:
                metrics["capture_steps"] = []
        return out
