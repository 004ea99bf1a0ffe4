"""Cost-to-go probes: how much closer to the goal one straight move in each of B directions brings the robot.

An auxiliary training target that the simulator gives for free at every step (for cpu-small-v2's
perception, issue "the expert's cost-to-go around the robot"): for a pose, the expert's goal field
(:class:`navol.nav.goal_field.GoalField`, the cost the expert's labels descend) and B directions spread
evenly over ``fov_deg`` centred on the heading (base frame, counter-clockwise, the first the rightmost, as
:func:`navol.nav.clearance_rays.ray_angles`), the probe of direction b is

    (C(p_b) − C(x)) / radius,   p_b = x + radius · (cos θ_b, sin θ_b),

clipped to [−1, 1]: −1 where that move gains its whole length on the goal, +1 where it loses it. A
direction the robot cannot drive ``radius`` along (its clearance ray, :func:`clearance_rays`, is shorter)
or whose end has no finite cost is +1: blocked is as bad as driving away. Unlike the clearance rays it
depends on the goal: a policy that has to predict it from its image tokens and its goal token must know
which way around the wall ahead leads on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from navol.config import check_range
from navol.nav.clearance_rays import ClearanceRaysConfig, as_poses, clearance_rays, ray_angles
from navol.nav.goal_field import GoalField

__all__ = ["CostToGoConfig", "cost_to_go_probes"]


@dataclass(frozen=True)
class CostToGoConfig:
    """The probe set of the cost-to-go target."""

    num_bearings: int = 0  # probe directions B (0 = no cost-to-go probes)
    fov_deg: float = 360.0  # directions spread evenly over this angle centred on the heading [deg]
    radius: float = 1.0  # length of the straight move each probe scores [m]

    def __post_init__(self) -> None:
        check_range(self, "num_bearings", 0)
        check_range(self, "fov_deg", 0.0, 360.0)
        check_range(self, "radius", 0.0, lo_open=True)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def rays(self) -> ClearanceRaysConfig:
        """The clearance rays along the probe directions, clipped at ``radius``."""
        return ClearanceRaysConfig(num_rays=self.num_bearings, fov_deg=self.fov_deg, max_range=self.radius)


def cost_to_go_probes(field: GoalField, poses: np.ndarray, cfg: CostToGoConfig) -> np.ndarray:
    """Probes of ``field`` (over its own map) from each pose: (N, 3) world (x, y [m], yaw [rad]) -> (N, B)
    float32 in [−1, 1] (see the module). A pose without a finite cost gets 0 everywhere (no information:
    such a sample has no expert label either)."""
    poses = as_poses(poses, "cost_to_go_probes")
    n, b = len(poses), cfg.num_bearings
    if b == 0 or n == 0:
        return np.zeros((n, b), np.float32)
    ang = poses[:, 2:3] + ray_angles(cfg.rays())[None, :]                            # (N, B) world
    ends = poses[:, None, :2] + cfg.radius * np.stack([np.cos(ang), np.sin(ang)], -1)  # (N, B, 2)
    here = field.distance_at(poses[:, :2])                                            # (N,)
    there = field.distance_at(ends.reshape(-1, 2)).reshape(n, b)
    # a quarter cell of slack: clearance_rays reports a free run to within a quarter cell of the boundary
    open_ = clearance_rays(field.wmap, poses, cfg.rays()) >= cfg.radius - 0.25 * field.wmap.resolution
    with np.errstate(invalid="ignore"):
        gain = np.clip((there - here[:, None]) / cfg.radius, -1.0, 1.0)
    out = np.where(open_ & np.isfinite(there), gain, 1.0)
    out[~np.isfinite(here)] = 0.0
    return out.astype(np.float32)
