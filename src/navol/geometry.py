"""SE(2)/SE(3) helpers and the frame conventions of NavOL.

World frame: z up. Base frame: x forward, y left, z up (REP-103). Yaw is
counter-clockwise from world +x, wrapped to (-pi, pi]. Camera optical frame
(for rendering): x right, y down, z forward (pixel u right, v down).
Poses are ``(x, y, yaw)`` arrays; batched arrays lead with ``num_envs``.

Trajectories (expert labels, policy actions, every Agent's output) are
:data:`NUM_WAYPOINTS` (K) cumulative ``(x, y, yaw)`` waypoints in the current
base frame, the first one a step ahead, nominally :data:`WAYPOINT_SPACING` apart.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "NUM_WAYPOINTS",
    "WAYPOINT_SPACING",
    "wrap_angle",
    "world_to_base",
    "base_to_world",
    "se2_matrix",
    "camera_pose",
    "OPTICAL_FROM_CAMERA_BODY",
]

#: K, the waypoints of a trajectory (NavDP's and NavOL's 24-waypoint action).
NUM_WAYPOINTS = 24
#: Nominal arc length between consecutive waypoints [m] (NavDP's per-step clip: 0.25 m).
WAYPOINT_SPACING = 0.25


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles [rad] to (-pi, pi]. Any shape; returns the same type."""
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)
    if np.isscalar(a) or np.ndim(a) == 0:
        return float(w)
    return w.astype(np.result_type(np.asarray(a).dtype, np.float32))


def world_to_base(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Express world points in each base frame.

    points: (N, ..., 2) world xy [m]; poses: (N, 3) world (x, y, yaw) [m, rad].
    Returns (N, ..., 2) in the base frame (x forward, y left) [m].
    """
    points = np.asarray(points)
    poses = np.asarray(poses)
    n = poses.shape[0]
    extra = points.ndim - 2
    shape = (n,) + (1,) * extra
    c = np.cos(poses[:, 2]).reshape(shape)
    s = np.sin(poses[:, 2]).reshape(shape)
    dx = points[..., 0] - poses[:, 0].reshape(shape)
    dy = points[..., 1] - poses[:, 1].reshape(shape)
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1).astype(points.dtype, copy=False)


def base_to_world(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Inverse of :func:`world_to_base`: (N, ..., 2) base xy -> world xy [m]."""
    points = np.asarray(points)
    poses = np.asarray(poses)
    n = poses.shape[0]
    shape = (n,) + (1,) * (points.ndim - 2)
    c = np.cos(poses[:, 2]).reshape(shape)
    s = np.sin(poses[:, 2]).reshape(shape)
    x, y = points[..., 0], points[..., 1]
    wx = c * x - s * y + poses[:, 0].reshape(shape)
    wy = s * x + c * y + poses[:, 1].reshape(shape)
    return np.stack([wx, wy], axis=-1).astype(points.dtype, copy=False)


def se2_matrix(poses: np.ndarray) -> np.ndarray:
    """(N, 3) poses (x, y, yaw) -> (N, 3, 3) homogeneous base-to-world transforms."""
    poses = np.asarray(poses, dtype=np.float64)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    m = np.zeros((poses.shape[0], 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = c, -s, poses[:, 0]
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = s, c, poses[:, 1]
    m[:, 2, 2] = 1.0
    return m


# Rotation taking optical-frame vectors (x right, y down, z forward) to the
# camera body frame (x forward, y left, z up).
OPTICAL_FROM_CAMERA_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera_pose(poses: np.ndarray, floor_z: np.ndarray | float, height: np.ndarray | float,
                pitch: np.ndarray | float) -> np.ndarray:
    """Camera-to-world transforms of cameras mounted on bases.

    poses: (N, 3) base (x, y, yaw) [m, rad]; floor_z: floor height [m] (scalar or (N,));
    height: mount height above the floor [m]; pitch: [rad], negative looks down, no roll.
    Returns (N, 4, 4) float64 transforms from the camera **optical** frame
    (x right, y down, z forward) to the world frame.
    """
    poses = np.asarray(poses, dtype=np.float64)
    n = poses.shape[0]
    yaw = poses[:, 2]
    pitch = np.broadcast_to(np.asarray(pitch, dtype=np.float64), (n,))
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    # body frame: Rz(yaw) @ Ry(-pitch) (pitch negative looks down => nose down about +y)
    rz = np.zeros((n, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = cy, -sy, sy, cy, 1.0
    ry = np.zeros((n, 3, 3))
    ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1], ry[:, 2, 0], ry[:, 2, 2] = cp, -sp, 1.0, sp, cp
    body = rz @ ry
    t = np.zeros((n, 4, 4))
    t[:, :3, :3] = body @ OPTICAL_FROM_CAMERA_BODY
    t[:, 0, 3] = poses[:, 0]
    t[:, 1, 3] = poses[:, 1]
    t[:, 2, 3] = np.broadcast_to(np.asarray(floor_z, dtype=np.float64), (n,)) + np.broadcast_to(
        np.asarray(height, dtype=np.float64), (n,))
    t[:, 3, 3] = 1.0
    return t
