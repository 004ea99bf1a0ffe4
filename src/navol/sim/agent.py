"""The ``Agent`` protocol (the one of NavOL: the simulator drives it, the benchmark evaluates it) and
the simulator's two reference agents.

An Agent drives N envs (docs/sim.md): ``reset(env_ids)`` forgets per-env state
of envs starting new episodes; ``act(obs) -> (N, K, 3) float32`` cumulative
waypoints (x, y, yaw) [m, rad] in each env's current base frame, first waypoint
one step ahead (K = :data:`navol.geometry.NUM_WAYPOINTS`). ``obs`` is the env's
observation dict: ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) float32 z-depth
[m] (0 = invalid), ``goal`` (N, 2) float32 point goal [m] in the base frame.
An agent may also offer ``act_envs(obs, env_ids) -> (M, K, 3)`` for a subset of its
envs (``obs`` holds their M rows); the evaluator calls it once some envs have no episode
left, so they cost nothing (:class:`navol.bench.registry.PolicyAgent` has it).
Privileged agents (``privileged = True``) also read the env's ``info`` (passed
as ``act(obs, info)``, or from the ``source`` they were given); the benchmark
passes them the expert labels in ``obs`` (:class:`navol.bench.baselines.OracleAgent`).
Agents that never look at the images declare ``blind = True``; the evaluator then renders none
(the episodes are the same: images do not change the dynamics).

* :class:`ExpertAgent` follows the expert labels the env attached to the
  observation (``info["expert"]``); where a label is invalid it falls back to
  the straight line to the goal.
* :class:`StraightLineAgent` drives the straight line to the point goal, blind
  to obstacles (a lower bound every policy should beat).
"""

from __future__ import annotations

from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from navol.errors import InputError
from navol.geometry import NUM_WAYPOINTS, WAYPOINT_SPACING

__all__ = ["Agent", "ExpertAgent", "StraightLineAgent", "straight_line"]


@runtime_checkable
class Agent(Protocol):
    """Anything that can drive NavEnv and that the benchmark can evaluate (see the module doc)."""

    def reset(self, env_ids: np.ndarray) -> None:
        """Forget per-env state of envs ``env_ids`` ((M,) int): they start new episodes."""

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """(N, K, 3) float32 base-frame waypoints (x, y, yaw) [m, rad] for the N envs."""


def straight_line(goal: np.ndarray, num: int = NUM_WAYPOINTS, spacing: float = WAYPOINT_SPACING) -> np.ndarray:
    """(N, num, 3) float32 waypoints every ``spacing`` [m] on the straight line to base-frame goals
    (N, 2) [m], ending at (and padded with) the goal; yaw = the goal bearing."""
    goal = np.asarray(goal, np.float64)
    if goal.ndim != 2 or goal.shape[1] != 2 or not np.isfinite(goal).all():
        raise InputError(f"straight_line: goal must be finite (N, 2) base-frame xy [m], got {goal.shape}")
    d = np.linalg.norm(goal, axis=1, keepdims=True)
    unit = np.divide(goal, d, out=np.zeros_like(goal), where=d > 1e-9)
    s = np.minimum(spacing * np.arange(1, num + 1)[None, :], d)  # (N, num)
    xy = unit[:, None, :] * s[..., None]
    yaw = np.broadcast_to(np.arctan2(goal[:, 1], goal[:, 0])[:, None], s.shape)
    return np.concatenate([xy, yaw[..., None]], axis=-1).astype(np.float32)


class StraightLineAgent:
    """Waypoints along the straight line to ``obs["goal"]`` (num waypoints, spacing [m])."""

    privileged = False

    def __init__(self, num_waypoints: int = NUM_WAYPOINTS, spacing: float = WAYPOINT_SPACING):
        self.num_waypoints, self.spacing = int(num_waypoints), float(spacing)

    def reset(self, env_ids: np.ndarray) -> None:
        """Stateless: nothing to forget."""

    def act(self, obs: Mapping[str, Any], info: Mapping[str, Any] | None = None) -> np.ndarray:
        if "goal" not in obs:
            raise InputError(f"StraightLineAgent: observation has no 'goal'; keys {sorted(obs)}")
        return straight_line(obs["goal"], self.num_waypoints, self.spacing)


class ExpertAgent:
    """The oracle: the env's expert label for the current state.

    source: an object with ``last_info`` (the NavEnv), used when ``act`` gets no info.
    """

    privileged = True

    def __init__(self, source: Any = None):
        self.source = source
        self._fallback = StraightLineAgent()

    def reset(self, env_ids: np.ndarray) -> None:
        """Stateless: the labels are recomputed by the env every step."""

    def act(self, obs: Mapping[str, Any], info: Mapping[str, Any] | None = None) -> np.ndarray:
        info = info if info is not None else getattr(self.source, "last_info", None)
        if not info or "expert" not in info:
            raise InputError("ExpertAgent: no expert labels (enable NavEnvConfig.expert_labels and pass "
                             "the env's info or the env as source)")
        wp = np.asarray(info["expert"]["waypoints"], np.float32).copy()
        valid = np.asarray(info["expert"]["valid"], bool)
        if not valid.all():
            wp[~valid] = self._fallback.act({"goal": np.asarray(obs["goal"])[~valid]})[:, :wp.shape[1]]
        return wp
