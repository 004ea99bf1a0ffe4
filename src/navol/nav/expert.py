"""The privileged ``Expert``: optimal 24-waypoint labels for N agents in one call.

For every agent: snap the pose onto free space if it touches an obstacle, descend
its goal field for the look-ahead distance, string-pull the descent into the raw
keypoint path, post-process it (:mod:`navol.nav.postprocess`), sample
``num_waypoints`` points every ``spacing`` metres of arc length and express them in
the agent's base frame. Everything is vectorised over agents; per-agent grids are
packed into persistent :class:`~navol.nav.grid_batch.GridBank` buffers so only
fields that changed since the last call are copied.

Planning cost: ``cost="clearance"`` (travel time, slower near obstacles) is the
default: its paths keep away from walls, which a waypoint tracker would otherwise
clip at corners. ``cost="geodesic"`` gives the paper's pure shortest paths. Both
are measured in closed loop (expert-driven NavEnv, success, SPL and collisions per
cost) by ``benchmarks/sim.py expert`` and ``benchmarks/planner.py --closed-loop N``;
the README lists the latest figures with their command. SPL's L is always the pure
geodesic (:func:`navol.nav.path.geodesic_distance`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field as dc_field
from typing import Sequence

import numpy as np

from navol.config import check_choice, check_range
from navol.errors import InputError, PlanningError
from navol.geometry import NUM_WAYPOINTS, WAYPOINT_SPACING, base_to_world, world_to_base, wrap_angle
from navol.nav.bearing_limit import limit_bearing
from navol.nav.goal_field import COSTS, GoalField, GoalFieldConfig
from navol.nav.grid_batch import STOP, GridBank, GridBatch
from navol.nav.path import Polylines, descend, polyline_lengths, snap_to_free, string_pull, tighten
from navol.nav.postprocess import PostprocessConfig, process_paths
from navol.nav.safety import SafetyConfig, safety_score
from navol.nav.walkable import WalkableMap

__all__ = ["ExpertConfig", "Expert", "ExpertLabels", "Plan"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExpertConfig:
    """How the expert plans and labels."""

    num_waypoints: int = NUM_WAYPOINTS  # waypoints per label (K)
    spacing: float = WAYPOINT_SPACING  # arc length between waypoints [m]
    cost: str = "clearance"  # goal-field cost: 'clearance' (travel time, keeps away from walls) or 'geodesic'
    on_failure: str = "invalid"  # 'invalid' marks failed labels invalid, 'raise' raises PlanningError
    lookahead_margin: float = 1.0  # path planned beyond the last waypoint (spline support) [m]
    start_snap: float = 0.3  # poses off free space are moved onto it within this [m]
    los_step: float = 1.0  # line-of-sight sample spacing [cells] (outputs are re-checked on free space)
    max_keypoints: int = 48  # keypoint budget per path
    exact_pull: bool = False  # sub-cell line of sight and path tightening for the raw path (slower)
    pull_margin: float = -1.0  # shortcuts keep the descent's clearance up to this beyond the radius
                               # [m]; -1 = auto: 0 for geodesic, goal_field.ramp for clearance
    max_bearing_deg: float = 180.0  # labels starting further off the heading (0.5 m along) are rotated
                                    # about the base to this bearing, so the MPC tracker turns toward
                                    # them (nav/bearing_limit.py) [deg]; 180 = labels as planned
    postprocess: PostprocessConfig = dc_field(default_factory=PostprocessConfig)
    goal_field: GoalFieldConfig = dc_field(default_factory=GoalFieldConfig)
    safety: SafetyConfig = dc_field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        check_range(self, "num_waypoints", 1, 4096)
        check_range(self, "spacing", 0.0, lo_open=True)
        check_choice(self, "cost", COSTS)
        check_choice(self, "on_failure", ("invalid", "raise"))
        check_range(self, "lookahead_margin", 0.0)
        check_range(self, "start_snap", 0.0)
        check_range(self, "los_step", 0.05, 1.0)
        check_range(self, "max_keypoints", 2, 10000)
        check_range(self, "max_bearing_deg", 0.0, 180.0, lo_open=True)
        if self.pull_margin != -1.0:
            check_range(self, "pull_margin", 0.0)

    @property
    def effective_pull_margin(self) -> float:
        """The string-pulling margin actually used [m]."""
        if self.pull_margin >= 0:
            return self.pull_margin
        return self.goal_field.ramp if self.cost == "clearance" else 0.0


@dataclass
class ExpertLabels:
    """Expert labels of N agents.

    waypoints: (N, K, 3) float32 cumulative (x [m], y [m], yaw [rad]) in each agent's base
    frame, first = first step ahead, zeros where invalid; valid: (N,) bool; safety: (N,)
    float32 safety score of the label; cost_to_go: (N,) float32 field value at the pose
    [m for geodesic, s for clearance cost], inf if unreachable; path_length: (N,) float32
    length of the raw keypoint path inside the look-ahead window [m]; num_keypoints: (N,)
    int32 points of that raw path incl. both ends; reached_goal: (N,) bool the window
    contains the goal; reason: list of N failure reasons ('' when valid).
    """

    waypoints: np.ndarray
    valid: np.ndarray
    safety: np.ndarray
    cost_to_go: np.ndarray
    path_length: np.ndarray
    num_keypoints: np.ndarray
    reached_goal: np.ndarray
    reason: list


@dataclass
class Plan:
    """World-frame plan of N agents: raw keypoint paths, processed points and headings.

    raw: :class:`Polylines` world [m]; xy: (N, K, 2) float64 world [m]; heading: (N, K) world
    yaw [rad]; ok: (N,) bool; reason: list of N strings; cost_to_go: (N,) float64 field value at
    the (snapped) pose; reached: (N,) bool the window contains the goal; grids: the batch used.
    """

    raw: Polylines
    xy: np.ndarray
    heading: np.ndarray
    ok: np.ndarray
    reason: list
    cost_to_go: np.ndarray
    reached: np.ndarray
    grids: GridBatch


class Expert:
    """Batched privileged planner. ``Expert(cfg)``; :meth:`field` builds goal fields with the
    configured cost; :meth:`query` labels N agents."""

    def __init__(self, cfg: ExpertConfig = ExpertConfig()):
        self.cfg = cfg
        self._field_bank = GridBank(np.inf)
        self._clear_bank = GridBank(0.0)
        self._dir_bank = GridBank(STOP, np.uint8)

    def field(self, wmap: WalkableMap, goal_xy: np.ndarray) -> GoalField:
        """Goal field of ``goal_xy`` (2,) world [m] on ``wmap`` with the configured cost."""
        return GoalField.compute(wmap, goal_xy, self.cfg.cost, self.cfg.goal_field)

    # ---------------------------------------------------------------- batching
    def _batch(self, fields: Sequence[GoalField], wmaps: Sequence[WalkableMap]) -> GridBatch:
        n = len(fields)
        geo: dict[int, tuple] = {}
        h = np.empty(n, np.int64)
        w = np.empty(n, np.int64)
        res = np.empty(n)
        origin = np.empty((n, 2))
        radius = np.empty(n)
        for k, (f, m) in enumerate(zip(fields, wmaps)):
            g = geo.get(id(m))
            if g is None:
                g = geo[id(m)] = (m.shape[0], m.shape[1], m.resolution, m.origin, m.agent_radius)
            if f.values.shape != m.shape:
                raise InputError(f"Expert.query: agent {k}: field shape {f.values.shape} does not match "
                                 f"map {m.name} shape {m.shape}")
            h[k], w[k], res[k], origin[k], radius[k] = g
        f_off = self._field_bank.offsets([f.values for f in fields])
        c_off = self._clear_bank.offsets([m.clearance for m in wmaps])
        d_off = self._dir_bank.offsets([f.descent_dirs for f in fields])
        return GridBatch(h, w, res, origin, self._field_bank.flat, f_off, self._clear_bank.flat, c_off, radius,
                         self._dir_bank.flat, d_off)

    # --------------------------------------------------------------- planning
    def plan(self, poses: np.ndarray, fields: Sequence[GoalField], wmaps=None, num_waypoints: int | None = None,
             postprocess: PostprocessConfig | None = None) -> Plan:
        """World-frame plans for (N, 3) world poses; see :class:`Plan`. ``wmaps``: one map, N maps,
        or None (each field's own map). ``num_waypoints`` overrides the config (e.g. full paths)."""
        cfg = self.cfg
        poses = np.asarray(poses, np.float64)
        n = poses.shape[0]
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise InputError(f"Expert: poses must be (N, 3) world (x, y, yaw), got {poses.shape}")
        if not np.isfinite(poses).all():
            bad = np.flatnonzero(~np.isfinite(poses).all(1))
            raise InputError(f"Expert: poses hold NaN or infinity (rows {bad[:5].tolist()})")
        if len(fields) != n:
            raise InputError(f"Expert: {len(fields)} fields for {n} agents")
        maps = _maps_for(fields, wmaps, n)
        num = int(num_waypoints or cfg.num_waypoints)
        grids = self._batch(fields, maps)
        start, ok_start = snap_to_free(grids, poses[:, :2], cfg.start_snap)
        goal = np.stack([f.goal for f in fields])
        start = np.where(ok_start[:, None], start, goal)  # failed (e.g. off-map) poses plan nothing
        ctg = grids.field_at(start)
        need = num * cfg.spacing + cfg.lookahead_margin
        max_steps = int(math.ceil(1.1 * need / grids.res.min())) + 2
        desc = descend(grids, start, goal, max_steps)
        raw = string_pull(grids, desc, cfg.max_keypoints, cfg.los_step, cfg.effective_pull_margin, cfg.exact_pull)
        if cfg.exact_pull and cfg.effective_pull_margin == 0:
            raw = tighten(grids, raw, step_cells=cfg.los_step)
        raw = _prepend_pose(raw, np.where(ok_start[:, None], poses[:, :2], start), start)
        xy, heading, ok_pts = process_paths(grids, raw, cfg.spacing, num, postprocess or cfg.postprocess)
        length = polyline_lengths(raw)
        still = length < 1e-6  # at the goal: keep the current heading
        heading[still] = poses[still, 2:3]
        reason = [""] * n
        short = ~desc.reached & (length < num * cfg.spacing - 1e-6)
        for k in range(n):
            if not fields[k].reachable:
                reason[k] = "goal not on free space"
            elif not ok_start[k]:
                reason[k] = f"pose more than {cfg.start_snap} m inside obstacles or off the map"
            elif not np.isfinite(ctg[k]):
                reason[k] = "goal unreachable from the pose (other island)"
            elif short[k]:
                reason[k] = "descent stopped before the goal"
            elif not ok_pts[k]:
                reason[k] = "processed path left free space"
        ok = np.array([r == "" for r in reason], bool)
        return Plan(raw, xy, heading, ok, reason, ctg, desc.reached, grids)

    def query(self, poses: np.ndarray, goals: np.ndarray, fields: Sequence[GoalField], wmaps=None) -> ExpertLabels:
        """Labels for N agents.

        poses: (N, 3) world (x, y, yaw) [m, rad]; goals: (N, 2) world xy [m] (must be the
        fields' goals); fields: N :class:`GoalField`; wmaps: one map, N maps or None (the
        fields' maps). Failures mark labels invalid or raise (``cfg.on_failure``).
        """
        poses = np.asarray(poses, np.float64)
        goals = np.asarray(goals, np.float64)
        if goals.shape != (poses.shape[0], 2):
            raise InputError(f"Expert.query: goals must be (N, 2) world xy with N = {poses.shape[0]}, "
                             f"got {goals.shape}")
        for k, f in enumerate(fields):
            if np.abs(f.requested_goal - goals[k]).max() > 1e-4:
                raise InputError(f"Expert.query: agent {k}: goal {goals[k].tolist()} is not the goal of its "
                                 f"field {f.requested_goal.tolist()}")
        if poses.shape[0] == 0:
            k = self.cfg.num_waypoints
            return ExpertLabels(np.zeros((0, k, 3), np.float32), np.zeros(0, bool), np.zeros(0, np.float32),
                                np.zeros(0, np.float32), np.zeros(0, np.float32), np.zeros(0, np.int32),
                                np.zeros(0, bool), [])
        p = self.plan(poses, fields, wmaps)
        n, kw = p.xy.shape[0], p.xy.shape[1]
        if self.cfg.on_failure == "raise" and not p.ok.all():
            bad = np.nonzero(~p.ok)[0]
            maps = _maps_for(fields, wmaps, n)
            msg = "; ".join(f"agent {i} on {maps[i].name}: {p.reason[i]}" for i in bad[:8])
            raise PlanningError(f"Expert: {bad.size} of {n} labels failed: {msg}")
        wp = np.zeros((n, kw, 3), np.float32)
        base = world_to_base(p.xy, poses)
        wp[..., :2] = base
        wp[..., 2] = wrap_angle(p.heading - poses[:, 2:3])
        wp[~p.ok] = 0.0
        xy = p.xy
        if self.cfg.max_bearing_deg < 180.0:  # labels the tracker would not turn toward
            wp = limit_bearing(wp, math.radians(self.cfg.max_bearing_deg))
            xy = base_to_world(wp[..., :2].astype(np.float64), poses)
        d = p.grids.clearance_at(xy)
        safety = np.where(p.ok, safety_score(d, self.cfg.safety.d_safe, self.cfg.safety.alpha,
                                             self.cfg.safety.reduce), 0.0).astype(np.float32)
        return ExpertLabels(wp, p.ok.copy(), safety, p.cost_to_go.astype(np.float32),
                            polyline_lengths(p.raw).astype(np.float32), p.raw.count.astype(np.int32),
                            p.reached.copy(), p.reason)


def _maps_for(fields: Sequence[GoalField], wmaps, n: int) -> list:
    if wmaps is None:
        return [f.wmap for f in fields]
    if isinstance(wmaps, WalkableMap):
        return [wmaps] * n
    maps = list(wmaps)
    if len(maps) != n:
        raise InputError(f"Expert: {len(maps)} maps for {n} agents")
    return maps


def _prepend_pose(raw: Polylines, pose_xy: np.ndarray, start: np.ndarray) -> Polylines:
    """Insert the original pose before the snapped start where they differ."""
    moved = np.hypot(*(pose_xy - start).T) > 1e-9
    if not moved.any():
        return raw
    n, k, _ = raw.points.shape
    pts = np.concatenate([raw.points, raw.points[:, -1:]], axis=1)
    rows = np.nonzero(moved)[0]
    pts[rows, 1:] = raw.points[rows]
    pts[rows, 0] = pose_xy[rows]
    count = raw.count + moved
    return Polylines(pts, count)
