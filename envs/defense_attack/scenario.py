"""
The defense-and-attack game of seed 002 (Huang et al.), batched in numpy over env copies.

One ``DefenseAttackCore`` steps ``n_copies`` games at once; the PettingZoo env runs one copy, the native VecEnv many.
Every copy draws its random numbers from its own generator, so both give identical games for identical seeds.
Equation numbers refer to the paper; [C] choices are SPEC 3.2's, each a field of ``DefenseAttackConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from envs.core.actions import discrete_to_simplex, simplex_to_force
from envs.core.physics import ParticlePhysics, clamp_to_walls


@dataclass(frozen=True)
class DefenseAttackConfig:
    """
    :param n_attackers: attackers N
    :param n_defenders: defenders M
    :param attacker_policy: ``rule`` (scripted, straight at the zone at full speed) or ``learned`` (attackers are agents)
    :param lam: lambda of eq. (7) between the team term (eq. 8) and the own-distance term (eqs. 9-10) [C B6]
    :param max_cycles: episode length; the episode is truncated there [P Table 1]
    :param terminate_when_all_stopped: end the episode when no attacker is active [C B7]
    :param alpha: sensitivity of eq. (5) [C B2]
    :param damping: MPE velocity damping [C B1]
    :param dt: time step [P]
    :param field_size: half-width of the field [P]
    :param agent_radius: body radius [P]
    :param zone_radius: defense zone radius, centred at the origin [P]
    :param attacker_spawn_min: attackers start farther than this from the zone centre [P]
    :param defender_spawn_max: defenders start closer than this [P]
    :param attacker_max_speed: [P]
    :param defender_max_speed: [P]
    :param hit_radius: an attacker this close to the centre hits the zone (default zone + agent radius) [C B3]
    :param capture_radius: a defender this close captures an attacker (default two radii) [C B3]
    :param nearest_over: attackers the own-distance term looks at: ``active`` [C B8] or ``all`` (eq. 10 literally)
    :param event_bonus: added to every defender's reward per capture, subtracted per hit (0: the paper's reward)
    :param attacker_event_bonus: learned attackers only: added to an attacker's reward when it hits the zone,
        subtracted when it is captured (0: eq. 6 alone); the mirror of ``event_bonus``, reported apart from MAR
    :param attacker_shaping_gamma: learned attackers only: when > 0, potential-based shaping (Ng, Harada & Russell
        1999) ``gamma * Phi(s') - Phi(s)`` with ``Phi = -|p| / (1 - gamma)`` is added to eq. (6), so that an
        attacker's reward becomes its progress towards the zone, ``(|p| - |p'|) / (1 - gamma)``; for a learner with
        the same ``gamma`` the optimal policies stay those of eq. (6), but the state-only part of the values, which
        swamps the one-step effect of an action, is gone; reported apart from MAR (0: eq. 6 alone)
    :param time_in_obs: append t / max_cycles to every observation
    :param attacker_order: how a defender's observation lists the attackers: ``index`` (Appendix A) or ``threat``
        (active attackers nearest the zone first, stopped ones last), which makes the slot of the most urgent
        attacker the same in every state
    :param status_in_obs: append one flag per attacker (1 active, 0 hit or captured), in the order the observation
        lists them (a stopped attacker is otherwise told apart from an active one only by its zero velocity)
    :param action_type: ``simplex`` (Box(0, 1, (5,)) [left, right, up, down, stop]) or ``discrete`` (Discrete(5))
    """

    n_attackers: int = 2
    n_defenders: int = 2
    attacker_policy: Literal["rule", "learned"] = "rule"
    lam: float = 0.5
    max_cycles: int = 40
    terminate_when_all_stopped: bool = False
    alpha: float = 5.0
    damping: float = 0.25
    dt: float = 0.1
    field_size: float = 1.0
    agent_radius: float = 0.08
    zone_radius: float = 0.1
    attacker_spawn_min: float = 0.9
    defender_spawn_max: float = 0.4
    attacker_max_speed: float = 0.4
    defender_max_speed: float = 1.0
    hit_radius: float | None = None
    capture_radius: float | None = None
    nearest_over: Literal["active", "all"] = "active"
    event_bonus: float = 0.0
    attacker_event_bonus: float = 0.0
    attacker_shaping_gamma: float = 0.0
    time_in_obs: bool = False
    attacker_order: Literal["index", "threat"] = "index"
    status_in_obs: bool = False
    action_type: Literal["simplex", "discrete"] = "simplex"
    physics: ParticlePhysics = field(init=False)

    def __post_init__(self) -> None:
        checks = {
            "attacker_policy": (self.attacker_policy, ("rule", "learned")),
            "nearest_over": (self.nearest_over, ("active", "all")),
            "action_type": (self.action_type, ("simplex", "discrete")),
            "attacker_order": (self.attacker_order, ("index", "threat")),
        }
        for name, (value, allowed) in checks.items():
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        if self.n_attackers < 1 or self.n_defenders < 1:
            raise ValueError(f"need at least one attacker and one defender, got {self.n_attackers}v{self.n_defenders}")
        if self.max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1, got {self.max_cycles}")
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lam must be in [0, 1], got {self.lam}")
        if not 0.0 <= self.attacker_shaping_gamma < 1.0:
            raise ValueError(
                f"attacker_shaping_gamma must be in [0, 1) (the attackers' learner's gamma, 0 for none), got "
                f"{self.attacker_shaping_gamma}"
            )
        object.__setattr__(self, "physics", ParticlePhysics(dt=self.dt, damping=self.damping))

    @property
    def hit_distance(self) -> float:
        """Distance to the centre at which an attacker hits the zone."""
        return self.zone_radius + self.agent_radius if self.hit_radius is None else self.hit_radius

    @property
    def capture_distance(self) -> float:
        """Attacker-defender distance at which a capture happens."""
        return 2 * self.agent_radius if self.capture_radius is None else self.capture_radius

    @property
    def agents(self) -> list[str]:
        """Agent names: learned attackers first (the paper's observation order), then defenders."""
        attackers = [f"attacker_{i}" for i in range(self.n_attackers)] if self.attacker_policy == "learned" else []
        return attackers + [f"defender_{j}" for j in range(self.n_defenders)]

    @property
    def obs_dim(self) -> int:
        """4 (N + M), plus N status flags and one time feature when enabled."""
        return 4 * (self.n_attackers + self.n_defenders) + self.n_attackers * int(self.status_in_obs) + int(self.time_in_obs)

    def observation_space(self) -> spaces.Box:
        """:return: the observation space of every agent"""
        return spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)

    def action_space(self) -> spaces.Space:
        """:return: the action space of every agent"""
        if self.action_type == "discrete":
            return spaces.Discrete(5)
        return spaces.Box(0.0, 1.0, (5,), np.float32)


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
        self.att_pos[copies], self.def_pos[copies] = _spawn([rngs[b] for b in copies], self.config)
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


def _first_accepted(candidates: np.ndarray, accepted: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the first ``count`` accepted candidates (in draw order) and whether the row had enough."""
    order = np.argsort(~accepted, axis=1, kind="stable")[:, :count]
    return np.take_along_axis(candidates, order[..., None], axis=1), accepted.sum(axis=1) >= count


def _spawn(rngs: list[np.random.Generator], c: DefenseAttackConfig) -> tuple[np.ndarray, np.ndarray]:
    """
    Starts of several copies: attackers uniform in the field with ``|p| > attacker_spawn_min``, defenders uniform
    with ``|p| < defender_spawn_max``, by rejection sampling in the square. Each copy draws one block of candidates
    from its own generator; a copy short of either team (rare) draws more blocks, so the draws of a copy never depend
    on the other copies.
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
