"""The safety score the critic learns: v' = -reduce(1[d_i < d_safe]) + alpha * sum(d_{i+1} - d_i).

``d_i`` is the obstacle distance of waypoint i — the walkable map's clearance
(distance to the nearest non-walkable cell boundary, metres; not reduced by the
agent radius). The paper sums the indicator; the NavOL code averages it
(``reduce="mean"``). The second term telescopes to alpha * (d_K - d_1): paths
moving away from obstacles score higher.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from navol.config import check_choice, check_range
from navol.errors import InputError
from navol.geometry import base_to_world

__all__ = ["SafetyConfig", "safety_score", "trajectory_safety"]


@dataclass(frozen=True)
class SafetyConfig:
    """Parameters of the safety score."""

    d_safe: float = 0.5  # waypoints closer than this to an obstacle count as unsafe [m]
    alpha: float = 0.1  # weight of the clearance-progress term
    reduce: str = "sum"  # "sum" (paper) or "mean" (NavOL code) over the unsafe indicators

    def __post_init__(self) -> None:
        check_range(self, "d_safe", 0.0)
        check_range(self, "alpha", 0.0)
        check_choice(self, "reduce", ("sum", "mean"))


def safety_score(distances: np.ndarray, d_safe: float = 0.5, alpha: float = 0.1, reduce: str = "sum") -> np.ndarray:
    """Safety score of trajectories from their waypoints' obstacle distances.

    distances: (..., K) float [m] obstacle distance of each waypoint. Returns (...,) float32
    ``-reduce_i 1[d_i < d_safe] + alpha * sum_i (d_{i+1} - d_i)``.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim < 1 or d.shape[-1] < 1:
        raise InputError(f"safety_score: distances must be (..., K) with K >= 1, got shape {d.shape}")
    if reduce not in ("sum", "mean"):
        raise InputError(f"safety_score: reduce must be 'sum' or 'mean', got {reduce!r}")
    unsafe = (d < d_safe).astype(np.float64)
    pen = unsafe.sum(-1) if reduce == "sum" else unsafe.mean(-1)
    progress = np.diff(d, axis=-1).sum(-1)
    return (-pen + alpha * progress).astype(np.float32)


def trajectory_safety(wmap, poses: np.ndarray, trajs: np.ndarray, cfg: SafetyConfig = SafetyConfig()) -> np.ndarray:
    """Safety scores of trajectories given in each agent's base frame.

    wmap: one :class:`~navol.nav.WalkableMap` or a sequence of N (one per agent);
    poses: (N, 3) world (x, y, yaw) [m, rad]; trajs: (N, K, 2|3) or (N, S, K, 2|3) base-frame
    waypoints [m] (yaw ignored). Returns (N,) or (N, S) float32.
    """
    poses = np.asarray(poses, np.float64)
    t = np.asarray(trajs, np.float64)
    if t.ndim not in (3, 4) or t.shape[0] != poses.shape[0] or t.shape[-1] not in (2, 3):
        raise InputError(f"trajectory_safety: trajs must be (N, [S,] K, 2|3) with N = {poses.shape[0]}, "
                         f"got {t.shape}")
    world = base_to_world(t[..., :2], poses)
    maps: Sequence = wmap if isinstance(wmap, (list, tuple)) else [wmap] * poses.shape[0]
    if len(maps) != poses.shape[0]:
        raise InputError(f"trajectory_safety: {len(maps)} maps for {poses.shape[0]} agents")
    d = np.empty(world.shape[:-1], np.float64)
    for m in {id(m): m for m in maps}.values():
        rows = np.array([i for i, mm in enumerate(maps) if mm is m])
        d[rows] = m.clearance_at(world[rows].reshape(-1, 2)).reshape(d[rows].shape)
    return safety_score(d, cfg.d_safe, cfg.alpha, cfg.reduce)
