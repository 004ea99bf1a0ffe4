"""``DiffDriveRobot``: N Dingo-like differential-drive bases integrated in one batch.

Kinematics: unicycle ``x' = v cos(yaw)``, ``y' = v sin(yaw)``, ``yaw' = w`` with the
command clipped to the velocity limits and, optionally, ramped by acceleration
limits. A control step (``control_dt``, 0.15 s as the anchors) is integrated in
``physics_dt`` sub-steps (0.01 s). Every sub-step is checked against a collision
map (``Collider``): a move that would bring the base centre closer than the agent
radius to an obstacle never happens; with ``collision="stop"`` the base stays put
(it may still turn in place), with ``"slide"`` the part of the move that goes
into the obstacle (along the clearance gradient) is removed and the rest is tried
(then the same with a small step away from the obstacle).
Either way the step counts as a collision.

Poses are world ``(x, y, yaw)`` [m, rad], yaw wrapped to (-pi, pi]; velocities
``(v, w)`` [m/s, rad/s]; wheel speeds [rad/s] (left, right).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from navol.config import check, check_choice, check_range
from navol.errors import InputError
from navol.geometry import wrap_angle
from navol.nav.grid_batch import GridBank
from navol.nav.grid_lookup import flat_bilinear

__all__ = ["RobotConfig", "DiffDriveRobot", "Collider", "MapCollider", "StepResult",
           "wheel_speeds", "body_velocity"]


@dataclass(frozen=True)
class RobotConfig:
    """Limits, timing, collision handling and camera shake of the base."""

    v_min: float = 0.0  # lowest forward speed [m/s] (0: no reversing, as the anchors)
    v_max: float = 0.5  # highest forward speed [m/s]
    w_max: float = 0.5  # highest |yaw rate| [rad/s]
    accel_max: float = 0.0  # forward acceleration limit [m/s^2] (0 = none)
    ang_accel_max: float = 0.0  # yaw acceleration limit [rad/s^2] (0 = none)
    control_dt: float = 0.15  # one env step / control period [s]
    physics_dt: float = 0.01  # integration sub-step [s]
    collision: str = "slide"  # blocked moves: 'stop' (stay) or 'slide' (remove the part into the obstacle)
    wheel_radius: float = 0.0591  # wheel radius [m] (Dingo 0.0591)
    wheel_base: float = 0.22616  # distance between the wheels [m] (Dingo 0.22616)
    shake_height_std: float = 0.0  # camera shake: height noise std at full speed [m] (0 = off)
    shake_pitch_std_deg: float = 0.0  # camera shake: pitch noise std at full speed [deg]
    shake_yaw_std_deg: float = 0.0  # camera shake: yaw noise std at full speed [deg]

    def __post_init__(self) -> None:
        check_range(self, "v_max", 0.0, lo_open=True)
        check_range(self, "v_min", -self.v_max, self.v_max)
        check_range(self, "w_max", 0.0, lo_open=True)
        check_range(self, "accel_max", 0.0)
        check_range(self, "ang_accel_max", 0.0)
        check_range(self, "physics_dt", 0.0, lo_open=True)
        check_range(self, "control_dt", self.physics_dt)
        n = self.control_dt / self.physics_dt
        check(abs(n - round(n)) < 1e-6, "RobotConfig", "control_dt",
              f"must be a whole multiple of physics_dt={self.physics_dt}, got {self.control_dt}")
        check_choice(self, "collision", ("stop", "slide"))
        check_range(self, "wheel_radius", 0.0, lo_open=True)
        check_range(self, "wheel_base", 0.0, lo_open=True)
        for f in ("shake_height_std", "shake_pitch_std_deg", "shake_yaw_std_deg"):
            check_range(self, f, 0.0)

    @property
    def substeps(self) -> int:
        """Physics sub-steps per control step."""
        return int(round(self.control_dt / self.physics_dt))


class Collider(Protocol):
    """Tells whether base centres are clear of obstacles."""

    def clearance(self, xy: np.ndarray, env_ids: np.ndarray) -> np.ndarray:
        """(M, 2) world xy [m] of envs ``env_ids`` (M,) -> (M,) float margin [m]: obstacle distance
        minus the env's agent radius (>= 0 is allowed, < 0 would penetrate)."""


class MapCollider:
    """Collision margins from per-env walkable maps (:class:`navol.nav.WalkableMap`).

    wmaps: one map per env (the map of the env's level for its agent radius/height;
    envs may share map objects). margin = bilinear clearance - the map's agent radius +
    ``tolerance`` [m]. The planner's free space is a set of cells (clearance > radius at
    the cell centre, 8-connected), and bilinear clearance between two free cells can dip
    below the radius; the tolerance (default half a cell) keeps paths through one-cell-wide
    free passages drivable. The disc may then overlap the inflated map by at most that much.

    All envs' clearance grids are packed into one flat buffer (:class:`navol.nav.grid_batch.GridBank`,
    only new grids are copied on episode resets) so a query of any set of envs is a single
    vectorised bilinear lookup (outside a map: clearance 0).
    """

    def __init__(self, wmaps: Sequence, tolerance: float | None = None):
        self.wmaps = list(wmaps)
        self.tolerance = tolerance
        self._packed = None
        self._bank = None

    def set(self, env_id: int, wmap) -> None:
        """Replace env ``env_id``'s map (new episode)."""
        self.wmaps[int(env_id)] = wmap
        self._packed = None

    def _pack(self):
        if self._packed is None:
            if self._bank is None:
                self._bank = GridBank(0.0, np.float32)
            for e, wm in enumerate(self.wmaps):
                if wm is None:
                    raise InputError(f"MapCollider: env {e} has no map")
            # only grids not stored yet are copied (maps of one height bin share a grid)
            off = self._bank.offsets([wm.clearance for wm in self.wmaps])
            h = np.array([wm.clearance.shape[0] for wm in self.wmaps])
            w = np.array([wm.clearance.shape[1] for wm in self.wmaps])
            org = np.stack([wm.origin for wm in self.wmaps])
            res = np.array([wm.resolution for wm in self.wmaps])
            tol = 0.5 * res if self.tolerance is None else np.full(len(self.wmaps), self.tolerance)
            shift = np.array([wm.agent_radius for wm in self.wmaps]) - tol
            self._packed = (self._bank.flat, off, h, w, org, res, shift)
        return self._packed

    def clearance(self, xy: np.ndarray, env_ids: np.ndarray) -> np.ndarray:
        """(M, 2) world xy [m] of envs ``env_ids`` (M,) -> (M,) float64 collision margin [m] (see the class doc)."""
        flat, off, h, w, org, res, shift = self._pack()
        e = np.asarray(env_ids, np.int64)
        c = (xy[:, 0] - org[e, 0]) / res[e]
        r = (xy[:, 1] - org[e, 1]) / res[e]
        return flat_bilinear(flat, off[e], h[e], w[e], c, r, outside=0.0) - shift[e]


@dataclass
class StepResult:
    """What one control step did. collided: (N,) bool, some sub-step was blocked;
    distance: (N,) float64 path length travelled [m]."""

    collided: np.ndarray
    distance: np.ndarray


def wheel_speeds(v: np.ndarray, w: np.ndarray, cfg: RobotConfig) -> np.ndarray:
    """Diff-drive inverse kinematics: (N,) v [m/s], w [rad/s] -> (N, 2) wheel speeds
    (left, right) [rad/s]."""
    half = cfg.wheel_base / 2.0
    return np.stack([(v - w * half) / cfg.wheel_radius, (v + w * half) / cfg.wheel_radius], -1)


def body_velocity(wheels: np.ndarray, cfg: RobotConfig) -> np.ndarray:
    """Forward kinematics: (N, 2) wheel speeds (left, right) [rad/s] -> (N, 2) (v, w)."""
    wl, wr = wheels[..., 0] * cfg.wheel_radius, wheels[..., 1] * cfg.wheel_radius
    return np.stack([(wl + wr) / 2.0, (wr - wl) / cfg.wheel_base], -1)


class DiffDriveRobot:
    """N bases. ``poses`` (N, 3) float64 world (x, y, yaw); ``vel`` (N, 2) float64 current
    (v, w); ``collider`` a :class:`Collider` (set before stepping)."""

    def __init__(self, num_envs: int, cfg: RobotConfig | None = None, collider: Collider | None = None):
        self.cfg = cfg or RobotConfig()
        self.num_envs = int(num_envs)
        self.poses = np.zeros((self.num_envs, 3))
        self.vel = np.zeros((self.num_envs, 2))
        self.collider = collider

    def reset(self, env_ids: np.ndarray, poses: np.ndarray) -> None:
        """Place envs ``env_ids`` (M,) at world poses (M, 3), at rest."""
        env_ids = np.asarray(env_ids, np.int64)
        self.poses[env_ids] = np.asarray(poses, np.float64).reshape(-1, 3)
        self.poses[env_ids, 2] = wrap_angle(self.poses[env_ids, 2])
        self.vel[env_ids] = 0.0

    def clip(self, cmds: np.ndarray) -> np.ndarray:
        """(N, 2) commands clipped to the velocity limits."""
        c = self.cfg
        return np.stack([np.clip(cmds[:, 0], c.v_min, c.v_max), np.clip(cmds[:, 1], -c.w_max, c.w_max)], 1)

    def step(self, cmds: np.ndarray) -> StepResult:
        """Apply commands (N, 2) (v [m/s], w [rad/s]) for one control step. Returns :class:`StepResult`."""
        cmds = np.asarray(cmds, np.float64)
        if cmds.shape != (self.num_envs, 2) or not np.isfinite(cmds).all():
            raise InputError(f"DiffDriveRobot.step: cmds must be finite ({self.num_envs}, 2), got {cmds.shape}")
        if self.collider is None:
            raise InputError("DiffDriveRobot.step: no collider set")
        c = self.cfg
        target = self.clip(cmds)
        collided = np.zeros(self.num_envs, bool)
        dist = np.zeros(self.num_envs)
        ids = np.arange(self.num_envs)
        for _ in range(c.substeps):
            self.vel = self._ramp(self.vel, target)
            v, w = self.vel[:, 0], self.vel[:, 1]
            yaw = self.poses[:, 2]
            # exact arc integration (midpoint heading) of the unicycle over one sub-step
            mid = yaw + 0.5 * w * c.physics_dt
            move = np.stack([v * np.cos(mid), v * np.sin(mid)], 1) * c.physics_dt
            new_xy, blocked = self._resolve(self.poses[:, :2], move, ids)
            collided |= blocked
            dist += np.hypot(*(new_xy - self.poses[:, :2]).T)
            self.poses[:, :2] = new_xy
            self.poses[:, 2] = wrap_angle(yaw + w * c.physics_dt)
            if np.any(blocked) and c.collision == "stop":
                self.vel[blocked, 0] = 0.0
        return StepResult(collided, dist)

    def _ramp(self, vel: np.ndarray, target: np.ndarray) -> np.ndarray:
        c = self.cfg
        out = target.copy()
        for k, a in ((0, c.accel_max), (1, c.ang_accel_max)):
            if a > 0:
                dv = np.clip(target[:, k] - vel[:, k], -a * c.physics_dt, a * c.physics_dt)
                out[:, k] = vel[:, k] + dv
        return out

    def _resolve(self, xy: np.ndarray, move: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """New positions (N, 2) and blocked mask (N,) for proposed moves; never penetrates."""
        moving = np.flatnonzero(np.abs(move).sum(1) > 0)
        new = xy.copy()
        blocked = np.zeros(len(xy), bool)
        if moving.size == 0:
            return new, blocked
        cand = xy[moving] + move[moving]
        ok = self.collider.clearance(cand, ids[moving]) >= 0
        new[moving[ok]] = cand[ok]
        bad = moving[~ok]
        blocked[bad] = True
        if bad.size and self.cfg.collision == "slide":
            g = self._gradient(xy[bad], ids[bad])
            m = move[bad]
            into = np.minimum(np.einsum("ij,ij->i", m, g), 0.0)
            slide = m - into[:, None] * g
            # a base resting on the boundary moves along a level set of the clearance, which
            # rounding may still block: then also step away from the obstacle by half the move
            push = slide + 0.5 * np.linalg.norm(m, axis=1, keepdims=True) * g
            todo = np.ones(bad.size, bool)
            for cand_move in (slide, push):
                k = np.flatnonzero(todo)
                if k.size == 0:
                    break
                cand = xy[bad[k]] + cand_move[k]
                ok2 = self.collider.clearance(cand, ids[bad[k]]) >= 0
                new[bad[k[ok2]]] = cand[ok2]
                todo[k[ok2]] = False
        return new, blocked

    def _gradient(self, xy: np.ndarray, ids: np.ndarray, h: float = 0.02) -> np.ndarray:
        """(M, 2) unit clearance gradient (central differences, step ``h`` [m])."""
        m = len(xy)
        pts = np.concatenate([xy + [h, 0], xy - [h, 0], xy + [0, h], xy - [0, h]])
        c = self.collider.clearance(pts, np.tile(ids, 4)).reshape(4, m)
        g = np.stack([c[0] - c[1], c[2] - c[3]], 1)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        return np.divide(g, n, out=np.zeros_like(g), where=n > 1e-12)

    def camera_shake(self, rng: np.random.Generator, env_ids: np.ndarray | None = None) -> np.ndarray:
        """(M, 3) camera offsets (d_height [m], d_pitch [rad], d_yaw [rad]) drawn with ``rng``,
        scaled by |v| / v_max (motion-induced shake); zeros when all shake stds are 0."""
        c = self.cfg
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        std = np.array([c.shake_height_std, np.radians(c.shake_pitch_std_deg), np.radians(c.shake_yaw_std_deg)])
        if not std.any():
            return np.zeros((len(ids), 3))
        scale = np.abs(self.vel[ids, 0]) / c.v_max
        return rng.standard_normal((len(ids), 3)) * std * scale[:, None]
