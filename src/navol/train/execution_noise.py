"""DART-style execution noise for expert data collection (Laskey et al. 2017, "DART").

Expert-only data contains no state the expert would not visit: no robot
pressed against a wall, no heading far off the path. A policy trained on it
meets such states as soon as it errs and has never seen a label for them
(compounding error). DART injects noise into the *executed* action while the
*label* of every visited state stays the expert's clean plan from that state,
so the data holds recovery labels.

Here the executed trajectory is the expert's, rotated about the base origin by
a per-env heading offset θ; θ is held for a random number of steps (so the
robot really drifts off the path, as a policy with a bias would) and redrawn
from U(-max, +max), or set to 0 with probability ``clean_prob``. Labels are not
touched (:func:`navol.train.collect.collect_dataset` stores the clean label).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navol.config import check_range

__all__ = ["ExecutionNoiseConfig", "ExecutionNoise", "rotate_trajectories"]


@dataclass(frozen=True)
class ExecutionNoiseConfig:
    """Heading noise on the executed expert trajectory (0 = pure expert execution)."""

    max_deg: float = 0.0  # largest heading offset of the executed trajectory [deg] (0 = off; labels stay clean)
    clean_prob: float = 0.3  # probability that a newly drawn offset is 0 (clean expert execution)
    hold_min: int = 3  # fewest steps an offset is held before it is redrawn
    hold_max: int = 20  # most steps an offset is held before it is redrawn

    def __post_init__(self) -> None:
        check_range(self, "max_deg", 0.0, 180.0)
        check_range(self, "clean_prob", 0.0, 1.0)
        check_range(self, "hold_min", 1)
        check_range(self, "hold_max", self.hold_min)

    @property
    def enabled(self) -> bool:
        return self.max_deg > 0


def rotate_trajectories(trajs: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotate trajectories about the base origin.

    trajs: (N, K, 3) float32 cumulative (x, y, yaw), base frame [m, rad];
    theta: (N,) rotation [rad], counter-clockwise. Returns (N, K, 3) float32.
    """
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    out = np.empty_like(trajs)
    out[..., 0] = c * trajs[..., 0] - s * trajs[..., 1]
    out[..., 1] = s * trajs[..., 0] + c * trajs[..., 1]
    out[..., 2] = trajs[..., 2] + theta[:, None]
    return out


class ExecutionNoise:
    """Per-env held heading offsets; ``apply`` perturbs the trajectories to execute."""

    def __init__(self, cfg: ExecutionNoiseConfig, num_envs: int, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.theta = np.zeros(num_envs)
        self.left = np.zeros(num_envs, dtype=np.int64)

    def _redraw(self, idx: np.ndarray) -> None:
        c = self.cfg
        k = len(idx)
        theta = self.rng.uniform(-1.0, 1.0, k) * math.radians(c.max_deg)
        theta[self.rng.random(k) < c.clean_prob] = 0.0
        self.theta[idx] = theta
        self.left[idx] = self.rng.integers(c.hold_min, c.hold_max + 1, k)

    def reset(self, done: np.ndarray) -> None:
        """Start finished envs (bool (N,)) with a fresh draw."""
        idx = np.nonzero(done)[0]
        if len(idx):
            self._redraw(idx)

    def apply(self, trajs: np.ndarray) -> np.ndarray:
        """(N, K, 3) expert trajectories -> the perturbed ones to execute (copy; input unchanged)."""
        if not self.cfg.enabled:
            return trajs.copy()
        expired = np.nonzero(self.left <= 0)[0]
        if len(expired):
            self._redraw(expired)
        self.left -= 1
        return rotate_trajectories(trajs, self.theta).astype(np.float32)
