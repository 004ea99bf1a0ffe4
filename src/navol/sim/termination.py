"""Pure functions deciding how NavEnv episodes end and what they earn.

Terminations as in NavDP's and NavOL's evaluation code: **arrive** = planar distance to the
goal < 1.0 m and speed < 0.5 m/s; **stuck** = the largest displacement from the
position at the start of the last 30 steps is < 0.1 m; **timeout** (truncation)
= 120 s. Terminated and truncated stay separate. Success = arrive. SPL =
success * L / max(L, P) with L the geodesic start-goal distance and P the path
travelled (Anderson et al. 2018).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navol.config import check_range

__all__ = ["TerminationConfig", "RewardConfig", "arrived", "stuck", "timed_out", "reward", "spl",
           "REASONS"]

#: Termination reasons reported in ``info["reason"]`` ("" = running).
REASONS = ("", "arrive", "stuck", "timeout")


@dataclass(frozen=True)
class TerminationConfig:
    """Thresholds of the episode ends."""

    arrive_distance: float = 1.0  # arrive: planar distance to the goal below this [m]
    arrive_speed: float = 0.5  # arrive: forward speed below this [m/s]
    stuck_steps: int = 30  # stuck window [steps] (30 x 0.15 s = 4.5 s)
    stuck_distance: float = 0.1  # stuck: largest displacement within the window below this [m]
    max_time: float = 120.0  # timeout (truncation) after this much simulated time [s]

    def __post_init__(self) -> None:
        check_range(self, "arrive_distance", 0.0, lo_open=True)
        check_range(self, "arrive_speed", 0.0, lo_open=True)
        check_range(self, "stuck_steps", 1, 100000)
        check_range(self, "stuck_distance", 0.0)
        check_range(self, "max_time", 0.0, lo_open=True)


@dataclass(frozen=True)
class RewardConfig:
    """reward = progress * (geodesic distance decrease [m]) + success * arrived - collision * collided."""

    progress: float = 1.0  # weight of the geodesic progress [1/m]
    success: float = 10.0  # bonus on arrival
    collision: float = 0.1  # penalty per colliding step


def arrived(dist_to_goal: np.ndarray, speed: np.ndarray, cfg: TerminationConfig) -> np.ndarray:
    """(N,) bool: planar distance (N,) [m] < arrive_distance and |speed| (N,) [m/s] < arrive_speed."""
    return (np.asarray(dist_to_goal) < cfg.arrive_distance) & (np.abs(speed) < cfg.arrive_speed)


def stuck(history: np.ndarray, steps: np.ndarray, cfg: TerminationConfig) -> np.ndarray:
    """(N,) bool from the last ``stuck_steps + 1`` positions ``history`` (N, W + 1, 2) [m] (oldest
    first) and the episode step counts (N,): the window is full and every position stays within
    ``stuck_distance`` of its first one."""
    disp = np.hypot(*(history - history[:, :1]).transpose(2, 0, 1)).max(axis=1)
    return (np.asarray(steps) >= cfg.stuck_steps) & (disp < cfg.stuck_distance)


def timed_out(elapsed: np.ndarray, cfg: TerminationConfig) -> np.ndarray:
    """(N,) bool: simulated episode time (N,) [s] reached max_time."""
    return np.asarray(elapsed) >= cfg.max_time - 1e-9


def reward(prev_geodesic: np.ndarray, geodesic: np.ndarray, arrive: np.ndarray, collided: np.ndarray,
           cfg: RewardConfig) -> np.ndarray:
    """(N,) float32 reward: geodesic progress [m] (0 where a distance is not finite), arrival
    bonus, collision penalty."""
    ok = np.isfinite(prev_geodesic) & np.isfinite(geodesic)
    prog = np.where(ok, np.where(ok, prev_geodesic, 0.0) - np.where(ok, geodesic, 0.0), 0.0)
    return (cfg.progress * prog + cfg.success * arrive - cfg.collision * collided).astype(np.float32)


def spl(success: np.ndarray, shortest: np.ndarray, travelled: np.ndarray) -> np.ndarray:
    """(N,) float64 success weighted by path length: S * L / max(L, P) (0 where L is not finite)."""
    shortest = np.asarray(shortest, np.float64)
    ok = np.isfinite(shortest) & (shortest > 0)
    denom = np.maximum(np.where(ok, shortest, 1.0), np.asarray(travelled, np.float64))
    return np.where(ok & np.asarray(success, bool), np.where(ok, shortest, 0.0) / np.maximum(denom, 1e-12), 0.0)
