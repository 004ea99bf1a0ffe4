"""``limit_bearing``: turn labels that start behind the robot into ones a waypoint tracker executes.

A diff-drive base whose plan starts far behind it has to turn on the spot first. The MPC
tracker of the NavOL code (:mod:`navol.sim.controller`: position-only cost, 1.5 s horizon,
|w| <= 0.5 rad/s) does not do that: turning on the spot lowers no position error within its
horizon, so a standing robot given a straight plan at 120 deg or more stays where it is (up to
105 deg it turns toward the plan; ``benchmarks/contact_recovery.py`` measures this per
bearing). The benchmark's stuck rule then ends the episode. So an expert label whose start
points further off the heading than ``max_bearing`` is rotated about the base origin, as a
whole, until it points at ``max_bearing`` on the same side: the tracker turns toward it, and
the next label, planned from the turned pose, is the planned path again once it is within reach.
"""

from __future__ import annotations

import numpy as np

from navol.geometry import wrap_angle

__all__ = ["label_bearing", "limit_bearing", "BEARING_ARC"]

#: arc length along a label at which its bearing is measured [m]
BEARING_ARC = 0.5


def label_bearing(waypoints: np.ndarray, arc: float = BEARING_ARC) -> np.ndarray:
    """Signed bearing [rad] (left +) of the first waypoint at least ``arc`` metres along each
    label (its last waypoint if the label is shorter); 0 for an all-zero label.

    waypoints: (N, K, 3) cumulative (x, y, yaw) [m, m, rad] in each base frame -> (N,) float64.
    """
    wp = np.asarray(waypoints, np.float64)
    seg = np.diff(np.concatenate([np.zeros((wp.shape[0], 1, 2)), wp[:, :, :2]], 1), axis=1)
    s = np.cumsum(np.linalg.norm(seg, axis=2), axis=1)
    k = np.where((s >= arc).any(1), np.argmax(s >= arc, axis=1), wp.shape[1] - 1)
    p = wp[np.arange(wp.shape[0]), k, :2]
    return np.where(np.hypot(p[:, 0], p[:, 1]) > 1e-9, np.arctan2(p[:, 1], p[:, 0]), 0.0)


def limit_bearing(waypoints: np.ndarray, max_bearing: float, arc: float = BEARING_ARC) -> np.ndarray:
    """Labels rotated about the base origin so that none starts more than ``max_bearing`` [rad]
    off the heading (see the module doc); labels within it are returned unchanged.

    waypoints: (N, K, 3) cumulative (x, y, yaw) in each base frame, float32 or float64 ->
    the same shape and dtype (a rotated label's yaws turn with its points, wrapped to (-pi, pi];
    the other labels are copied bit for bit).
    """
    wp = np.asarray(waypoints)
    b = label_bearing(wp, arc)
    turn = np.where(np.abs(b) > max_bearing, np.sign(b) * max_bearing - b, 0.0)  # (N,) rotation [rad]
    out = wp.copy()
    rows = np.flatnonzero(turn)
    if rows.size == 0:
        return out
    t = turn[rows]
    c, s = np.cos(t)[:, None], np.sin(t)[:, None]
    x, y = wp[rows, :, 0].astype(np.float64), wp[rows, :, 1].astype(np.float64)
    out[rows, :, 0] = c * x - s * y
    out[rows, :, 1] = s * x + c * y
    out[rows, :, 2] = wrap_angle(wp[rows, :, 2].astype(np.float64) + t[:, None])
    return out
