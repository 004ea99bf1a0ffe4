"""A classical reactive planner on depth: local cost map + dynamic-window arc search.

The family of methods that iPlanner / ViPlanner learn to replace: each step,
the current depth image is back-projected into base-frame points, points
between ``obstacle_min_height`` and the agent's height above the floor are
rasterised into a local occupancy grid, whose Euclidean distance transform is
the clearance map; a fan of circular arcs (curvatures x lengths, the
unicycle's reachable set — DWA, Fox, Burgard & Thrun 1997) is scored by
distance of the arc's end to the goal, clearance along the arc and turning,
arcs closer than ``agent_radius + margin`` to an obstacle are rejected (when
the robot is already closer than that, arcs must not get closer than it is),
and the best arc is returned as K waypoints. No map: it sees only the current
image (HFOV ~68 deg), so it fails in dead ends and on long detours. When no
arc is safe it turns on a tight arc towards the goal's side and keeps turning
that way until an arc is safe again (its only memory, cleared by ``reset``).

Depth is z-depth [m] (0 = invalid); the camera mount (height above floor,
pitch) comes from ``obs["camera_height"]`` / ``obs["camera_pitch"]`` ((N,),
[m] / [rad]) when the env provides them, else from the config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy import ndimage

from navol.bench.baselines import arc_waypoints, point_goal
from navol.config import check, check_range
from navol.errors import InputError
from navol.geometry import NUM_WAYPOINTS, camera_pose

__all__ = ["ReactiveDepthConfig", "ReactiveDepthAgent", "depth_to_base_points", "local_clearance"]


@dataclass(frozen=True)
class ReactiveDepthConfig:
    """Reactive depth planner (local cost map from depth + arc search)."""

    hfov_deg: float = 67.78  # camera horizontal field of view [deg] (square pixels, centred)
    camera_height: float = 0.3  # camera mount height above the floor [m] (when obs has no camera_height)
    camera_pitch_deg: float = 0.0  # mount pitch [deg], negative looks down (if obs lacks camera_pitch)
    agent_radius: float = 0.25  # robot radius [m]
    agent_height: float = 1.0  # points above this height [m] are passable
    obstacle_min_height: float = 0.08  # points below this height [m] are floor
    margin: float = 0.05  # extra clearance required beyond the radius [m]
    max_range: float = 5.0  # depth beyond this [m] is ignored
    grid_resolution: float = 0.05  # local cost map cell [m]
    grid_forward: float = 5.0  # grid extent ahead of the base [m]
    grid_side: float = 3.5  # grid half-width to each side [m]
    pixel_stride: int = 1  # use every n-th pixel row/column
    num_curvatures: int = 21  # curvature samples in [-max_curvature, max_curvature]
    max_curvature: float = 2.0  # tightest candidate arc [1/m]
    arc_lengths: tuple[float, ...] = (0.6, 1.2, 2.4)  # candidate arc lengths [m]
    goal_weight: float = 1.0  # weight of the arc end's distance to the goal [1/m]
    clearance_weight: float = 0.6  # weight of min clearance along the arc (capped) [1/m]
    clearance_cap: float = 0.8  # clearance beyond this [m] earns nothing more
    turn_weight: float = 0.05  # penalty per unit |curvature| [m]
    recovery_curvature: float = 4.0  # curvature of the in-place-ish turn when no arc is safe [1/m]
    num_waypoints: int = NUM_WAYPOINTS  # waypoints K

    def __post_init__(self) -> None:
        check_range(self, "hfov_deg", 1.0, 179.0)
        check_range(self, "agent_radius", 0.0, lo_open=True)
        check_range(self, "agent_height", 0.0, lo_open=True)
        check_range(self, "margin", 0.0)
        check_range(self, "grid_resolution", 0.01, 1.0)
        check_range(self, "grid_forward", 0.5)
        check_range(self, "grid_side", 0.5)
        check_range(self, "pixel_stride", 1)
        check_range(self, "num_curvatures", 1)
        check_range(self, "max_curvature", 0.0)
        check(len(self.arc_lengths) > 0 and min(self.arc_lengths) > 0, type(self).__name__, "arc_lengths",
              f"needs positive lengths, got {self.arc_lengths}")
        check_range(self, "recovery_curvature", 0.0, lo_open=True)


def depth_to_base_points(depth: np.ndarray, hfov_deg: float, height: np.ndarray, pitch: np.ndarray,
                         stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Back-project z-depth images into base-frame points.

    depth: (N, H, W) float32 z-depth [m], 0 = invalid; hfov_deg: horizontal
    FOV (square pixels, principal point at the image centre); height: (N,)
    camera height above the floor [m]; pitch: (N,) [rad], negative looks down.
    Returns points (N, P, 3) float32 in the base frame (x forward, y left,
    z up from the floor) [m] and valid (N, P) bool.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 3:
        raise InputError(f"depth must be (N, H, W) z-depth [m], got shape {depth.shape}")
    d = depth[:, ::stride, ::stride]
    n, h, w = depth.shape
    f = (w / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    u = ((np.arange(w) + 0.5 - w / 2.0) / f)[::stride]
    v = ((np.arange(h) + 0.5 - h / 2.0) / f)[::stride]
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), -1).reshape(-1, 3)
    t = camera_pose(np.zeros((n, 3)), 0.0, height, pitch)  # optical -> base (floor at z = 0)
    pts_opt = d.reshape(n, -1, 1) * rays[None].astype(np.float32)
    pts = np.einsum("nij,npj->npi", t[:, :3, :3].astype(np.float32), pts_opt) + t[:, None, :3, 3]
    return pts.astype(np.float32), d.reshape(n, -1) > 0


def local_clearance(points: np.ndarray, valid: np.ndarray, cfg: ReactiveDepthConfig) -> np.ndarray:
    """(N, GX, GY) float32 clearance [m]: distance from each local-grid cell to the nearest obstacle.

    points/valid from :func:`depth_to_base_points`; the grid spans x in [0,
    grid_forward), y in [-grid_side, grid_side) at grid_resolution; cells far
    from every obstacle get a large value. Cell (a, b) has centre
    ((a + 0.5) * res, -grid_side + (b + 0.5) * res).
    """
    res = cfg.grid_resolution
    gx, gy = int(round(cfg.grid_forward / res)), int(round(2 * cfg.grid_side / res))
    z = points[..., 2]
    obst = valid & (z > cfg.obstacle_min_height) & (z < cfg.agent_height)
    obst &= np.hypot(points[..., 0], points[..., 1]) < cfg.max_range
    ix = np.floor(points[..., 0] / res).astype(np.int64)
    iy = np.floor((points[..., 1] + cfg.grid_side) / res).astype(np.int64)
    obst &= (ix >= 0) & (ix < gx) & (iy >= 0) & (iy < gy)
    out = np.empty((points.shape[0], gx, gy), np.float32)
    for e in range(points.shape[0]):
        occ = np.zeros((gx, gy), bool)
        occ[ix[e, obst[e]], iy[e, obst[e]]] = True
        out[e] = ndimage.distance_transform_edt(~occ) * res if occ.any() else 1e3
    return out


class ReactiveDepthAgent:
    """Memoryless depth-only local planner (see the module docstring)."""

    name = "reactive-depth"

    def __init__(self, cfg: ReactiveDepthConfig = ReactiveDepthConfig()):
        self.cfg = cfg
        curv = np.linspace(-cfg.max_curvature, cfg.max_curvature, cfg.num_curvatures)
        self._curv, self._len = (a.reshape(-1) for a in np.meshgrid(curv, np.asarray(cfg.arc_lengths)))
        self._turn = np.zeros(0)  # (N,) recovery turn direction: +1 left, -1 right, 0 none

    def reset(self, env_ids: np.ndarray) -> None:
        """Forget the recovery turn direction of envs ``env_ids``."""
        if self._turn.size:
            self._turn[np.asarray(env_ids, dtype=np.int64)] = 0.0

    def _mount(self, obs: Mapping[str, Any], n: int) -> tuple[np.ndarray, np.ndarray]:
        h = obs.get("camera_height", self.cfg.camera_height)
        p = obs.get("camera_pitch", math.radians(self.cfg.camera_pitch_deg))
        return (np.broadcast_to(np.asarray(h, np.float64), (n,)), np.broadcast_to(np.asarray(p, np.float64), (n,)))

    def _lookup(self, clear: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Nearest-cell clearance at base-frame points xy (N, C, P, 2); outside the grid: the cap."""
        res, cfg = self.cfg.grid_resolution, self.cfg
        ix = np.floor(xy[..., 0] / res).astype(np.int64)
        iy = np.floor((xy[..., 1] + cfg.grid_side) / res).astype(np.int64)
        gx, gy = clear.shape[1:]
        inside = (ix >= 0) & (ix < gx) & (iy >= 0) & (iy < gy)
        env = np.arange(clear.shape[0]).reshape(-1, 1, 1)
        vals = clear[env, np.clip(ix, 0, gx - 1), np.clip(iy, 0, gy - 1)]
        # behind the base (x < 0) is unseen: trust it as far as the robot's own radius
        return np.where(inside, vals, np.where(xy[..., 0] < 0, cfg.agent_radius + cfg.margin, cfg.clearance_cap))

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32 waypoints along the best safe arc for each env."""
        cfg = self.cfg
        goal = point_goal(obs)
        if "depth" not in obs:
            raise InputError(f"{self.name} needs obs['depth'] (N, H, W) z-depth [m]; keys: {sorted(obs)}")
        n = goal.shape[0]
        pts, valid = depth_to_base_points(obs["depth"], cfg.hfov_deg, *self._mount(obs, n), cfg.pixel_stride)
        clear = local_clearance(pts, valid, cfg)
        dist = np.linalg.norm(goal, axis=1)
        lengths = np.minimum(self._len[None, :], np.maximum(dist[:, None], 0.05))  # (N, C): stop at the goal
        curv = np.broadcast_to(self._curv[None, :], lengths.shape)
        samples = arc_waypoints(curv, lengths, 16)[..., :2]  # (N, C, 16, 2) checked points
        min_clear = self._lookup(clear, samples).min(axis=-1)  # (N, C)
        end = samples[:, :, -1, :]
        to_goal = np.linalg.norm(end - goal[:, None, :], axis=-1)
        score = (-cfg.goal_weight * to_goal + cfg.clearance_weight * np.minimum(min_clear, cfg.clearance_cap)
                 - cfg.turn_weight * np.abs(curv))
        here = self._lookup(clear, np.zeros((n, 1, 1, 2)))[:, 0, 0]  # clearance at the base now
        need = np.maximum(np.minimum(cfg.agent_radius + cfg.margin, here - 0.02), cfg.agent_radius)
        safe = min_clear >= need[:, None]
        score = np.where(safe, score, -np.inf)
        best = np.argmax(score, axis=1)
        rows = np.arange(n)
        out = arc_waypoints(curv[rows, best], lengths[rows, best], cfg.num_waypoints)
        if self._turn.size != n:
            self._turn = np.zeros(n)
        stuck = ~safe.any(axis=1)
        self._turn[~stuck] = 0.0
        new = stuck & (self._turn == 0)
        self._turn[new] = np.where(goal[new, 1] >= 0, 1.0, -1.0)
        if stuck.any():  # nothing safe: keep turning one way on a tight arc
            out[stuck] = arc_waypoints(self._turn[stuck] * cfg.recovery_curvature, np.full(int(stuck.sum()), 0.5),
                                       cfg.num_waypoints)
        return out.astype(np.float32)
