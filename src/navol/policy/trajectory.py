"""Trajectory <-> network-target conversion (NavDP's output convention).

A trajectory is ``K`` cumulative waypoints ``(x, y, yaw)`` in the current base
frame (x forward, y left, metres; yaw radians, counter-clockwise); the first
waypoint is the first step ahead, not the origin. The network predicts the
per-step deltas scaled by ``scale`` (4 in NavDP) and clipped to [-1, 1], so a
step is at most ``1 / scale`` (0.25 m, 0.25 rad) per component; the trajectory
is ``cumsum(target / scale)``.
"""

from __future__ import annotations

import torch

__all__ = ["trajectory_to_target", "target_to_trajectory", "TARGET_SCALE"]

#: NavDP's scale between per-step deltas and the network target.
TARGET_SCALE = 4.0


def trajectory_to_target(traj: torch.Tensor, scale: float = TARGET_SCALE, clip: bool = True) -> torch.Tensor:
    """Network target of a trajectory.

    traj: (..., K, 3) float32 cumulative (x [m], y [m], yaw [rad]) in the base frame.
    Returns (..., K, 3) float32 per-step deltas × ``scale``, clipped to [-1, 1]
    when ``clip`` (the first delta is measured from the origin).
    """
    if traj.ndim < 2 or traj.shape[-1] != 3:
        raise ValueError(f"traj must be (..., K, 3), got {tuple(traj.shape)}")
    prev = torch.cat([torch.zeros_like(traj[..., :1, :]), traj[..., :-1, :]], dim=-2)
    target = (traj - prev) * scale
    return target.clamp(-1.0, 1.0) if clip else target


def target_to_trajectory(target: torch.Tensor, scale: float = TARGET_SCALE, clip: bool = True) -> torch.Tensor:
    """Trajectory of a network output (inverse of :func:`trajectory_to_target`).

    target: (..., K, 3) float32 per-step deltas × ``scale``; clipped to [-1, 1]
    first when ``clip`` so every step respects the limit.
    Returns (..., K, 3) float32 cumulative (x [m], y [m], yaw [rad]), base frame.
    """
    if target.ndim < 2 or target.shape[-1] != 3:
        raise ValueError(f"target must be (..., K, 3), got {tuple(target.shape)}")
    if clip:
        target = target.clamp(-1.0, 1.0)
    return torch.cumsum(target / scale, dim=-2)
