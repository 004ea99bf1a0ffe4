"""Perturbed negative trajectories for the critic (NavDP-style trajectory augmentation).

The critic must tell safe from unsafe trajectories, but expert trajectories
are all safe; NavDP therefore also trains it on perturbed trajectories whose
safety is computed from the map. A negative here bends the expert's path: its
per-step displacements are rotated by an angle that grows along the path
(a heading offset plus a drift) and scaled in length, so it keeps the
trajectory format (K cumulative waypoints, each step within the 0.25 m clip)
while heading elsewhere, often into obstacles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["perturb_trajectories"]

MAX_STEP = 0.25  # [m] the network's per-step clip (NavDP's target: per-step deltas x 4 clipped to [-1, 1])


def perturb_trajectories(expert: np.ndarray, num: int, scale: float, rng: np.random.Generator) -> np.ndarray:
    """``num`` perturbed copies of each expert trajectory.

    expert: (N, K, 3) float cumulative (x, y, yaw), base frame [m, rad];
    scale: perturbation strength (0 = copies; 1 = heading offsets up to
    +-60 deg and drifts up to +-180 deg over the horizon). Returns
    (N, num, K, 3) float32 in the same frame and format; yaw of each waypoint
    is the heading of its step.
    """
    e = np.asarray(expert, dtype=np.float64)
    n, k, _ = e.shape
    xy = e[..., :2]
    steps = np.diff(np.concatenate([np.zeros((n, 1, 2)), xy], axis=1), axis=1)  # (N, K, 2)
    offset = rng.uniform(-1.0, 1.0, (n, num, 1)) * scale * np.pi / 3
    drift = rng.uniform(-1.0, 1.0, (n, num, 1)) * scale * np.pi
    theta = offset + drift * (np.arange(1, k + 1) / k)[None, None]            # (N, S, K)
    stretch = np.exp(rng.uniform(-0.5, 0.3, (n, num, 1)) * scale)
    c, s = np.cos(theta), np.sin(theta)
    sx, sy = steps[:, None, :, 0], steps[:, None, :, 1]
    new = np.stack([c * sx - s * sy, s * sx + c * sy], axis=-1) * stretch[..., None]
    length = np.linalg.norm(new, axis=-1, keepdims=True)
    new = new * np.minimum(1.0, MAX_STEP / np.maximum(length, 1e-12))
    pts = np.cumsum(new, axis=2)
    heading = np.arctan2(new[..., 1], new[..., 0])
    still = np.linalg.norm(new, axis=-1) < 1e-6
    base_yaw = np.broadcast_to(e[:, None, :, 2], heading.shape)
    yaw = np.where(still, base_yaw, heading)
    return np.concatenate([pts, yaw[..., None]], axis=-1).astype(np.float32)
