"""
Where AGVs lose time: per agent-step statistics of warehouse episodes, read from a ``WarehouseCore``'s state.

``StepRecorder.record(core)`` is called once per step, before the policy acts (states ``s_0 .. s_{T-1}``), on a core
whose copies all start their episodes together (the native VecEnv's). ``summary()`` then gives, over all recorded
agent-steps: how often the straight line to the target crosses a shelf grown by the AGV radius (``blocked``, the
straight-line controller's test; always true in contact), how often the AGV touches a shelf or another AGV, the
share of shelf contacts while the segment from the AGV's centre to its target crosses the shelf itself (``behind``),
geodesic progress per step (``envs.warehouse.geodesic``) and the share of stalled steps, how often an AGV that
touched its target leaves it, the distance to go over time, and the per-AGV outcome split by whether the start's
straight line is blocked.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.core.shelves import box_signed_distance
from envs.warehouse.config import WarehouseConfig, parking_point
from envs.warehouse.geodesic import GeodesicField
from envs.warehouse.policies import segments_hit_boxes

#: A step is stalled when the AGV is away from its target and gains less than this geodesic distance (10 % of
#: the full-thrust speed along an axis).
STALL = 0.02
#: Distance to the target beyond which a stalled step is not a matter of braking on arrival.
FAR = 0.3
#: Steps at which the distance to go is reported.
REPORT_STEPS = (0, 5, 10, 15, 20, 24)


class StepRecorder:
    """
    Collects the state of every AGV at every step.

    :param config: the task (the core's config)
    """

    def __init__(self, config: WarehouseConfig) -> None:
        self.config = config
        self.geodesic = GeodesicField(config)
        self.rows: list[dict[str, np.ndarray]] = []
        self._fields: np.ndarray | None = None

    def record(self, core: Any) -> None:
        """:param core: a ``WarehouseCore`` (its ``pos``, ``vel``, ``goal``, ``t``)"""
        c = self.config
        pos, goal = np.array(core.pos), np.array(core.goal)
        if self._fields is None or (core.t == 0).any():
            self._fields = self.geodesic.fields(goal)
        geo, _ = self.geodesic.query(self._fields, pos, goal)
        park = parking_point(goal.reshape(-1, 2), c).reshape(goal.shape)
        blocked = segments_hit_boxes(pos.reshape(-1, 2), park.reshape(-1, 2), c.shelf_centres, c.shelf_half + c.agent_radius)
        behind = segments_hit_boxes(pos.reshape(-1, 2), goal.reshape(-1, 2), c.shelf_centres, c.shelf_half)
        if len(c.shelf_centres):
            signed, _ = box_signed_distance(pos, c.shelf_centres, c.shelf_half)
            shelf = (signed < c.agent_radius).any(axis=-1)
        else:
            shelf = np.zeros(pos.shape[:2], dtype=bool)
        delta = pos[:, :, None] - pos[:, None]
        apart = np.sqrt(np.einsum("bijd,bijd->bij", delta, delta)) + np.eye(pos.shape[1]) * 1e9
        self.rows.append(
            {
                "t": np.broadcast_to(np.asarray(core.t)[:, None], pos.shape[:2]).copy(),
                "dist": np.linalg.norm(pos - goal, axis=-1),
                "geo": geo,
                "blocked": blocked.reshape(pos.shape[:2]),
                "behind": behind.reshape(pos.shape[:2]),
                "shelf": np.asarray(shelf),
                "agv": (apart < 2 * c.agent_radius).any(axis=-1),
                "speed": np.linalg.norm(np.asarray(core.vel), axis=-1),
            }
        )

    def summary(self) -> dict[str, Any]:
        """:return: the statistics (shares in [0, 1], distances in metres, per agent-step unless named otherwise)"""
        c = self.config
        data = {k: np.stack([row[k] for row in self.rows]) for k in self.rows[0]}  # (steps, B, N)
        t = data["t"]
        away = data["dist"] > c.arrival_distance
        progress = data["geo"][:-1] - data["geo"][1:]
        same = t[1:] == t[:-1] + 1  # consecutive steps of one episode
        moving_away = away[:-1] & same
        stalled = progress < STALL
        far = data["dist"][:-1] > FAR
        touched = ~away
        left = touched[:-1] & away[1:] & same
        shelf, blocked = data["shelf"], data["blocked"]
        out: dict[str, Any] = {
            "agent_steps": int(t.size),
            "blocked_share": float(blocked.mean()),
            "blocked_share_away": float(blocked[away].mean()),
            "shelf_contact_share": float(shelf.mean()),
            "shelf_contacts_target_behind_shelf": float(data["behind"][shelf].mean()) if shelf.any() else float("nan"),
            "shelf_contact_given_blocked": float(shelf[blocked].mean()) if blocked.any() else float("nan"),
            "shelf_contact_given_clear": float(shelf[~blocked].mean()),
            "agv_contact_share": float(data["agv"].mean()),
            "stalled_share_away": float(stalled[moving_away].mean()),
            "stalled_share_away_blocked": float(stalled[moving_away & blocked[:-1]].mean()),
            "stalled_share_away_clear": float(stalled[moving_away & ~blocked[:-1]].mean()),
            "stalled_share_away_clear_far": float(stalled[moving_away & ~blocked[:-1] & far].mean()),
            "near_share_away": float((~far[moving_away]).mean()),
            "geodesic_progress_away": float(progress[moving_away].mean()),
            "leaves_target_per_touch_step": float(left.sum() / max(touched[:-1].sum(), 1)),
            "mean_speed_touching": float(data["speed"][touched].mean()) if touched.any() else float("nan"),
            "distance_to_go": {int(s): float(data["dist"][t == s].mean()) for s in REPORT_STEPS if (t == s).any()},
            "geodesic_to_go": {int(s): float(data["geo"][t == s].mean()) for s in REPORT_STEPS if (t == s).any()},
        }
        # Per AGV and episode: is the straight line blocked at the start, and does it touch its target at the end?
        starts, ends = np.flatnonzero((t == 0).all(axis=(1, 2))), np.flatnonzero((t == t.max()).all(axis=(1, 2)))
        k = min(len(starts), len(ends))
        start_blocked = blocked[starts[:k]]
        arrived_end = ~away[ends[:k]]
        for name, mask in (("start_blocked", start_blocked), ("start_clear", ~start_blocked)):
            out[f"{name}_share"] = float(mask.mean())
            out[f"{name}_touching_at_last_step"] = float(arrived_end[mask].mean()) if mask.any() else float("nan")
        return out
