"""The benchmark's baselines and its oracle, as Agents (the protocol is :class:`navol.sim.agent.Agent`).

Agents that need privileged state (the oracle) declare ``privileged = True``;
the evaluator adds the env's expert labels to their observation.

Baselines here: :class:`StraightToGoalAgent` (drives along the straight line
to the goal, blind to obstacles) and :class:`RandomAgent` (seeded random
arcs). The reactive depth planner and the oracle live in their own modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from navol.config import check_range
from navol.errors import InputError
from navol.geometry import NUM_WAYPOINTS, WAYPOINT_SPACING, wrap_angle
from navol.nav.bearing_limit import limit_bearing
from navol.sim.agent import straight_line

__all__ = ["OracleAgent", "StraightToGoalConfig", "StraightToGoalAgent", "RandomAgentConfig", "RandomAgent",
           "point_goal", "arc_waypoints"]


def point_goal(obs: Mapping[str, Any]) -> np.ndarray:
    """obs["goal"] as (N, 2) float64 base-frame (x, y) [m]; :class:`InputError` if missing or malformed."""
    if "goal" not in obs:
        raise InputError(f"observation has no 'goal' (point goal); keys: {sorted(obs)}")
    g = np.asarray(obs["goal"], dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2 or not np.isfinite(g).all():
        raise InputError(f"obs['goal'] must be finite (N, 2) base-frame xy [m], got shape {g.shape}")
    return g


def arc_waypoints(curvature: np.ndarray, lengths: np.ndarray, num: int = NUM_WAYPOINTS) -> np.ndarray:
    """Waypoints along circular arcs from the base origin, heading +x.

    curvature: (...,) [1/m] (positive turns left); lengths: (...,) total arc
    length [m] (0 gives all-origin waypoints). Returns (..., num, 3) float64
    cumulative (x, y, yaw), evenly spaced in arc length, the first one
    ``length / num`` ahead; yaw wrapped to (-pi, pi].
    """
    k = np.asarray(curvature, dtype=np.float64)[..., None]
    s = np.asarray(lengths, dtype=np.float64)[..., None] * (np.arange(1, num + 1) / num)
    yaw = k * s
    small = np.abs(k) < 1e-9
    safe_k = np.where(small, 1.0, k)
    x = np.where(small, s, np.sin(yaw) / safe_k)
    y = np.where(small, 0.5 * k * s ** 2, (1.0 - np.cos(yaw)) / safe_k)
    return np.stack([x, y, wrap_angle(yaw)], axis=-1)


@dataclass(frozen=True)
class StraightToGoalConfig:
    """Straight-to-goal baseline: waypoints on the line to the goal, obstacles ignored."""

    spacing: float = WAYPOINT_SPACING  # waypoint spacing along the line [m]
    num_waypoints: int = NUM_WAYPOINTS  # waypoints K

    def __post_init__(self) -> None:
        check_range(self, "spacing", 0.0, 1.0, lo_open=True)
        check_range(self, "num_waypoints", 1)


class StraightToGoalAgent:
    """Drives straight at the goal (the goal's bearing), blind to obstacles: fails behind walls."""

    name = "straight-to-goal"
    blind = True  # acts on the goal alone: the evaluator renders no images for it

    def __init__(self, cfg: StraightToGoalConfig = StraightToGoalConfig()):
        self.cfg = cfg

    def reset(self, env_ids: np.ndarray) -> None:
        """Memoryless: nothing to reset."""

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32 waypoints along the line to obs["goal"]."""
        return straight_line(point_goal(obs), num=self.cfg.num_waypoints, spacing=self.cfg.spacing)


@dataclass(frozen=True)
class RandomAgentConfig:
    """Random baseline: an arc of random curvature, resampled every few steps."""

    max_curvature: float = 2.0  # |curvature| of the random arcs is uniform up to this [1/m]
    length: float = 2.0  # arc length [m]
    hold_steps: int = 8  # steps a sampled arc is kept before drawing a new one
    seed: int = 0  # seed of the agent's generator
    num_waypoints: int = NUM_WAYPOINTS  # waypoints K

    def __post_init__(self) -> None:
        check_range(self, "max_curvature", 0.0)
        check_range(self, "length", 0.0, lo_open=True)
        check_range(self, "hold_steps", 1)
        check_range(self, "num_waypoints", 1)


class RandomAgent:
    """Seeded random arcs, held ``hold_steps`` steps each (a chance-level lower bound).

    Deterministic for a seed and a fixed order of ``reset``/``act`` calls.
    """

    name = "random"
    blind = True  # acts on the goal alone: the evaluator renders no images for it

    def __init__(self, cfg: RandomAgentConfig = RandomAgentConfig()):
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self._curv = np.zeros(0)
        self._age = np.zeros(0, dtype=np.int64)

    def _ensure(self, n: int) -> None:
        if self._curv.size != n:
            self._curv = np.zeros(n)
            self._age = np.full(n, self.cfg.hold_steps, dtype=np.int64)

    def reset(self, env_ids: np.ndarray) -> None:
        """Force a fresh arc for envs ``env_ids`` on their next step."""
        ids = np.asarray(env_ids, dtype=np.int64)
        if self._age.size and ids.size:
            self._age[ids] = self.cfg.hold_steps

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32 waypoints along each env's current random arc."""
        n = point_goal(obs).shape[0]
        self._ensure(n)
        new = self._age >= self.cfg.hold_steps
        self._curv[new] = self.rng.uniform(-self.cfg.max_curvature, self.cfg.max_curvature, int(new.sum()))
        self._age[new] = 0
        self._age += 1
        lengths = np.full(n, self.cfg.length)
        return arc_waypoints(self._curv, lengths, self.cfg.num_waypoints).astype(np.float32)


class OracleAgent:
    """The privileged expert as an Agent (the upper bound): executes the expert's label.

    ``privileged = True``: the evaluator adds ``obs["expert_waypoints"]`` (N, K, 3)
    float32 base frame and ``obs["expert_valid"]`` (N,) bool, the env's expert
    labels for the current state. Where a label is invalid, the env's previous
    valid label is re-used (shifted trajectories are not recomputed), else the
    robot holds still (all-zero waypoints).
    """

    name = "oracle"
    privileged = True
    blind = True  # acts on the expert's labels: the evaluator renders no images for it

    def __init__(self, max_bearing_deg: float = 180.0) -> None:
        """``max_bearing_deg`` < 180: labels are limited as ``ExpertConfig.max_bearing_deg`` does
        (:func:`navol.nav.bearing_limit.limit_bearing`: one starting further off the heading is
        rotated to that bearing), so this is the expert with that option."""
        if not 0.0 < float(max_bearing_deg) <= 180.0:
            raise InputError(f"oracle max_bearing_deg: must be in (0, 180], got {max_bearing_deg}")
        self.max_bearing_deg = float(max_bearing_deg)
        if self.max_bearing_deg < 180.0:
            self.name = f"oracle@max_bearing_deg={self.max_bearing_deg:g}"
        self._last: np.ndarray | None = None

    def reset(self, env_ids: np.ndarray) -> None:
        """Forget the last valid label of envs ``env_ids``."""
        if self._last is not None:
            self._last[np.asarray(env_ids, dtype=np.int64)] = 0.0

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32: the expert labels in obs (see the class docstring)."""
        if "expert_waypoints" not in obs:
            raise InputError("OracleAgent needs obs['expert_waypoints'] (run it with expert labels on)")
        wp = np.asarray(obs["expert_waypoints"], dtype=np.float32)
        if self.max_bearing_deg < 180.0:
            wp = limit_bearing(wp, math.radians(self.max_bearing_deg))
        valid = np.asarray(obs.get("expert_valid", np.ones(wp.shape[0], bool)), dtype=bool)
        if self._last is None or self._last.shape != wp.shape:
            self._last = np.zeros_like(wp)
        self._last[valid] = wp[valid]
        return self._last.copy()
