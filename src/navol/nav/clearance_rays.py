"""Clearance rays: how far the robot could drive from its pose along each of R directions.

An auxiliary training target that the simulator gives for free at every step (for
cpu-small-v2's perception): for a pose and a walkable map, the distance along each ray,
from the robot's centre, to the first point where the robot no longer fits (the map's
``free`` mask already accounts for the agent radius and height, so the distance is the
robot body's, not the camera's: table legs, overhangs and a too-narrow gap all stop it).
Rays are spread evenly over ``fov_deg`` centred on the heading (base frame, angles
counter-clockwise, the first ray the rightmost), distances are clipped at ``max_range``.

A policy that has to predict these from its image tokens must encode where the free
space is — what its waypoints near the robot depend on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from navol.config import check_range
from navol.errors import InputError
from navol.nav.walkable import WalkableMap

__all__ = ["ClearanceRaysConfig", "ray_angles", "clearance_rays", "as_poses"]


@dataclass(frozen=True)
class ClearanceRaysConfig:
    """The ray set of the clearance-ray target."""

    num_rays: int = 0  # rays R (0 = no clearance rays)
    fov_deg: float = 180.0  # rays spread evenly over this angle centred on the heading [deg] (360: all round)
    max_range: float = 3.0  # distances are clipped at this [m]

    def __post_init__(self) -> None:
        check_range(self, "num_rays", 0)
        check_range(self, "fov_deg", 0.0, 360.0)
        check_range(self, "max_range", 0.0, lo_open=True)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def as_poses(poses: Any, who: str) -> np.ndarray:
    """``poses`` as (N, 3) float64 world (x, y [m], yaw [rad]); InputError naming ``who`` otherwise."""
    poses = np.asarray(poses, np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.isfinite(poses).all():
        raise InputError(f"{who}: poses must be finite (N, 3) world (x, y, yaw), got {poses.shape}")
    return poses


def ray_angles(cfg: ClearanceRaysConfig) -> np.ndarray:
    """(R,) float64 base-frame ray angles [rad], right to left (one ray: straight ahead; 360°: no
    ray repeated at ±180°)."""
    r = cfg.num_rays
    if r <= 1:
        return np.zeros(r)
    half = math.radians(cfg.fov_deg) / 2
    if cfg.fov_deg >= 360.0:
        return -math.pi + 2 * math.pi * np.arange(r) / r
    return np.linspace(-half, half, r)


def clearance_rays(wmap: WalkableMap, poses: np.ndarray, cfg: ClearanceRaysConfig) -> np.ndarray:
    """Free distance along each ray from each pose: (N, 3) world (x, y [m], yaw [rad]) -> (N, R) float32 [m].

    The rays are marched in steps of half a map cell; a ray's distance is the midpoint between
    its last free sample and its first blocked one (so within a quarter cell of the boundary),
    ``max_range`` when none is blocked, 0 when the pose itself is not free.
    """
    poses = as_poses(poses, "clearance_rays")
    n, r = len(poses), cfg.num_rays
    if r == 0 or n == 0:
        return np.zeros((n, r), np.float32)
    step = 0.5 * wmap.resolution
    s = step * np.arange(1, int(math.ceil(cfg.max_range / step)) + 1)             # (S,) [m]
    ang = poses[:, 2:3] + ray_angles(cfg)[None, :]                                  # (N, R) world
    d = np.stack([np.cos(ang), np.sin(ang)], -1)                                    # (N, R, 2)
    pts = poses[:, None, None, :2] + d[:, :, None, :] * s[None, None, :, None]      # (N, R, S, 2)
    blocked = ~wmap.is_free(pts.reshape(-1, 2)).reshape(n, r, len(s))
    hit = blocked.any(-1)
    first = np.argmax(blocked, -1)                                                   # first blocked sample
    dist = np.where(hit, s[first] - 0.5 * step, cfg.max_range)
    dist = np.minimum(dist, cfg.max_range)
    dist[~wmap.is_free(poses[:, :2])] = 0.0
    return dist.astype(np.float32)
