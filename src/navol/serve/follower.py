"""``TrajectoryFollower``: the latest served plan -> (v, w) at the robot's control rate.

A plan arrives late: it is expressed in the base frame of the moment its images
were taken, and the robot has moved since. :meth:`TrajectoryFollower.set_plan`
therefore takes the odometry pose of the base *at capture time* and stores the
plan in the odometry frame; every :meth:`~TrajectoryFollower.command` re-expresses
it in the *current* base frame, drops the part already driven (monotone
projection of the robot onto the plan) and hands it to the batched
:class:`~navol.sim.controller.MPCTracker`.

Frames: poses are odometry/world ``(x, y, yaw)`` [m, rad]; plans are cumulative
``(x, y, yaw)`` in the plan frame, which sits at ``plan_offset`` (the camera's
footprint, e.g. a camera mounted ahead of the base centre) in the base frame.

Blending: when a new plan arrives while one is being followed, the reference is
``(1 - a) old + a new`` with both sampled at the same arc lengths ahead of the
robot and ``a`` rising linearly from 0 to 1 over ``blend_time`` seconds, so the
command does not jump. A plan with (almost) no translation, such as NavDP's
turn-in-place stop trajectory, is executed as a rotation towards its final yaw.
A plan that starts behind the robot (bearing beyond ``turn_bearing``) is first
turned towards in place: the position-only MPC with v >= 0 has no gradient to
turn there (turning in place does not reduce its position error within the
horizon) and would otherwise stand still.
Plans older than ``max_plan_age`` are dropped (the robot stops).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navol.config import check, check_range
from navol.errors import InputError
from navol.geometry import base_to_world, world_to_base, wrap_angle
from navol.nav.path import sample_polyline
from navol.sim.controller import MPCConfig, MPCTracker

__all__ = ["FollowerConfig", "TrajectoryFollower", "compose_pose"]


@dataclass(frozen=True)
class FollowerConfig:
    """Timing, frames and reference sampling of the follower."""

    blend_time: float = 0.45  # a new plan takes over linearly within this time [s] (0 = at once)
    max_plan_age: float = 3.0  # plans older than this stop the robot [s]
    plan_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # pose (x, y, yaw) of the plan's frame (camera
        # footprint) in the base frame [m, rad]
    spacing: float = 0.1  # arc length between reference points handed to the MPC [m]
    num_points: int = 24  # reference points handed to the MPC
    min_length: float = 0.05  # remaining plans shorter than this [m] are executed as a rotation
    yaw_gain: float = 1.5  # w = yaw_gain x yaw error for rotation-only plans [1/s]
    yaw_tolerance: float = 0.05  # rotation-only plans stop within this yaw error [rad]
    turn_bearing: float = 1.2  # plan bearing beyond this [rad]: turn in place towards it before driving
    bearing_lookahead: float = 0.3  # arc length ahead of the robot where that bearing is measured [m]
    mpc: MPCConfig = field(default_factory=MPCConfig)

    def __post_init__(self) -> None:
        check_range(self, "blend_time", 0.0)
        check_range(self, "max_plan_age", 0.0, lo_open=True)
        check(len(self.plan_offset) == 3, "FollowerConfig", "plan_offset", "must be (x, y, yaw)")
        check_range(self, "spacing", 0.0, lo_open=True)
        check_range(self, "num_points", 2, 1000)
        check_range(self, "min_length", 0.0)
        check_range(self, "yaw_gain", 0.0, lo_open=True)
        check_range(self, "yaw_tolerance", 0.0, lo_open=True)
        check_range(self, "turn_bearing", 0.0, np.pi)
        check_range(self, "bearing_lookahead", 0.0, lo_open=True)


def compose_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` (N, 3) given in frame ``a`` (N, 3) -> the same pose in ``a``'s parent frame."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    xy = base_to_world(b[:, None, :2], a)[:, 0]
    return np.concatenate([xy, wrap_angle(a[:, 2] + b[:, 2])[:, None]], 1)


@dataclass
class _Plans:
    """Per-env plans in the odometry frame: polylines (N, P, 2) starting at the plan
    origin, final yaw (N,), receive time (N,), progress along the plan [m] (N,), valid (N,)."""

    points: np.ndarray
    yaw_end: np.ndarray
    stamp: np.ndarray
    progress: np.ndarray
    valid: np.ndarray

    @classmethod
    def empty(cls, n: int, p: int) -> "_Plans":
        return cls(np.zeros((n, p, 2)), np.zeros(n), np.full(n, -np.inf), np.zeros(n), np.zeros(n, bool))


class TrajectoryFollower:
    """Follows the latest plan of each of ``num_envs`` robots with one batched MPC."""

    def __init__(self, num_envs: int, cfg: FollowerConfig | None = None, tracker: MPCTracker | None = None):
        self.cfg = cfg or FollowerConfig()
        self.num_envs = int(num_envs)
        self.tracker = tracker or MPCTracker(self.num_envs, self.cfg.mpc)
        self._cur: _Plans | None = None
        self._old: _Plans | None = None
        self.last_reference: np.ndarray | None = None  # (N, M, 2) base-frame reference of the last command

    def reset(self, env_ids=None) -> None:
        """Forget the plans (and MPC warm starts) of ``env_ids`` (None = all)."""
        ids = np.arange(self.num_envs) if env_ids is None else np.atleast_1d(np.asarray(env_ids, np.int64))
        for p in (self._cur, self._old):
            if p is not None:
                p.valid[ids] = False
        self.tracker.reset(ids)

    def set_plan(self, trajectories: np.ndarray, capture_poses: np.ndarray, t: float, env_ids=None) -> None:
        """Take new plans.

        trajectories: (M, K, 3) float cumulative (x, y, yaw) [m, m, rad] in the plan frame
        of the capture instant; capture_poses: (M, 3) odometry pose of the base when the
        plan's images were taken; t: receive time [s] (the clock ``command`` gets);
        env_ids: (M,) envs the plans belong to (default: all, in order).
        """
        ids = np.arange(self.num_envs) if env_ids is None else np.atleast_1d(np.asarray(env_ids, np.int64))
        trajs = np.asarray(trajectories, np.float64)
        poses = np.asarray(capture_poses, np.float64).reshape(-1, 3)
        if trajs.ndim != 3 or trajs.shape[0] != len(ids) or trajs.shape[2] != 3 or not np.isfinite(trajs).all():
            raise InputError(f"trajectories: expected finite ({len(ids)}, K, 3), got {trajs.shape}")
        if poses.shape[0] != len(ids) or not np.isfinite(poses).all():
            raise InputError(f"capture_poses: expected finite ({len(ids)}, 3), got {poses.shape}")
        frame = compose_pose(poses, np.broadcast_to(np.asarray(self.cfg.plan_offset, float), poses.shape))
        pts = np.concatenate([np.zeros((len(ids), 1, 2)), trajs[..., :2]], 1)
        world = base_to_world(pts, frame)
        p = world.shape[1]
        if self._cur is None or self._cur.points.shape[1] != p:
            self._cur, self._old = _Plans.empty(self.num_envs, p), _Plans.empty(self.num_envs, p)
        for name in ("points", "yaw_end", "stamp", "progress", "valid"):
            getattr(self._old, name)[ids] = getattr(self._cur, name)[ids]
        self._cur.points[ids] = world
        self._cur.yaw_end[ids] = wrap_angle(frame[:, 2] + trajs[:, -1, 2])
        self._cur.stamp[ids] = float(t)
        self._cur.progress[ids] = 0.0
        self._cur.valid[ids] = True

    def _ahead(self, plans: _Plans, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World reference points (N, M, 2) ahead of the robots and remaining lengths (N,);
        updates each plan's monotone progress (the arc length of the robot's projection)."""
        pts = plans.points
        seg = np.diff(pts, axis=1)
        ln = np.hypot(seg[..., 0], seg[..., 1])
        cum = np.concatenate([np.zeros((len(pts), 1)), np.cumsum(ln, 1)], 1)
        rel = xy[:, None, :] - pts[:, :-1]
        frac = np.clip(np.einsum("npk,npk->np", rel, seg) / np.maximum(ln ** 2, 1e-12), 0.0, 1.0)
        proj = pts[:, :-1] + seg * frac[..., None]
        dist = np.hypot(*(proj - xy[:, None, :]).transpose(2, 0, 1))
        s_seg = cum[:, :-1] + frac * ln
        dist = np.where(s_seg + 1e-9 >= plans.progress[:, None], dist, np.inf)
        k = np.argmin(dist, axis=1)
        s0 = np.where(np.isfinite(dist.min(1)), s_seg[np.arange(len(pts)), k], plans.progress)
        plans.progress = np.maximum(plans.progress, s0)
        s = plans.progress[:, None] + self.cfg.spacing * np.arange(1, self.cfg.num_points + 1)[None]
        ref, _ = sample_polyline(pts, s)
        return ref, cum[:, -1] - plans.progress

    def command(self, poses: np.ndarray, t: float) -> np.ndarray:
        """(N, 2) commands (v [m/s], w [rad/s]) for the robots at odometry poses (N, 3) at time t [s].

        Envs without a live plan get (0, 0).
        """
        cfg = self.cfg
        poses = np.asarray(poses, np.float64)
        if poses.shape != (self.num_envs, 3) or not np.isfinite(poses).all():
            raise InputError(f"poses: expected finite ({self.num_envs}, 3), got {poses.shape}")
        cmds = np.zeros((self.num_envs, 2))
        if self._cur is None:
            return cmds
        cur, old = self._cur, self._old
        live = cur.valid & (t - cur.stamp <= cfg.max_plan_age)
        ref, remaining = self._ahead(cur, poses[:, :2])
        if cfg.blend_time > 0:
            a = np.clip((t - cur.stamp) / cfg.blend_time, 0.0, 1.0)
            blend = old.valid & (a < 1.0) & live
            if blend.any():
                ref_old, rem_old = self._ahead(old, poses[:, :2])
                ref = np.where(blend[:, None, None], (1 - a)[:, None, None] * ref_old + a[:, None, None] * ref, ref)
                remaining = np.where(blend, (1 - a) * rem_old + a * remaining, remaining)
        base_ref = world_to_base(ref, poses)
        self.last_reference = base_ref
        drive = live & (remaining >= cfg.min_length)
        look = base_ref[:, min(cfg.num_points, max(1, round(cfg.bearing_lookahead / cfg.spacing))) - 1]
        bearing = np.arctan2(look[:, 1], look[:, 0])
        behind = drive & (np.abs(bearing) > cfg.turn_bearing)
        cmds[behind, 1] = np.clip(cfg.yaw_gain * bearing[behind], -cfg.mpc.w_max, cfg.mpc.w_max)
        drive &= ~behind
        if drive.any():
            ids = np.flatnonzero(drive)
            trajs = np.concatenate([base_ref[ids], np.zeros((len(ids), cfg.num_points, 1))], -1)
            cmds[ids] = self.tracker.track(trajs, ids)
        turn = live & ~drive & ~behind
        if turn.any():
            err = wrap_angle(cur.yaw_end[turn] - poses[turn, 2])
            w = np.clip(cfg.yaw_gain * err, -cfg.mpc.w_max, cfg.mpc.w_max)
            cmds[turn, 1] = np.where(np.abs(err) > cfg.yaw_tolerance, w, 0.0)
        idle = ~drive
        if idle.any():
            self.tracker.reset(np.flatnonzero(idle))
        return cmds
