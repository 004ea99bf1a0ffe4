"""Trajectory <-> network-target conversion.

A trajectory is ``K`` cumulative waypoints ``(x, y, yaw)`` in the current base
frame (x forward, y left, metres; yaw radians, counter-clockwise); the first
waypoint is the first step ahead, not the origin. The network predicts the
per-step deltas, scaled and clipped to [-1, 1]; the trajectory is the
cumulative sum of the unscaled deltas. :class:`TargetConfig` says how:

* NavDP's convention (NavDP ``policy_network.py``: the trajectory is
  ``cumsum(output / 4)``; :data:`NAVDP_TARGET`, used for imported NavDP
  weights): every component × 4, so a step is at most 0.25 m **and 0.25 rad**.
  An expert path that turns more than 0.25 rad between two 0.25 m waypoints —
  every corner, and any first waypoint more than 14° off the robot's heading —
  is clipped: its yaw does not survive the round trip.
* NavOL's cpu-small convention (:data:`NAVOL_TARGET`): x, y × 4 as NavDP, yaw
  deltas wrapped to (-π, π] and × 1/π, so no yaw delta is ever clipped and every
  expert label round-trips exactly (yaw modulo 2π).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from navol.config import check_range

__all__ = ["TargetConfig", "NAVDP_TARGET", "NAVOL_TARGET", "TARGET_SCALE", "trajectory_to_target",
           "target_to_trajectory"]

#: NavDP's scale between per-step deltas and the network target.
TARGET_SCALE = 4.0


@dataclass(frozen=True)
class TargetConfig:
    """How per-step trajectory deltas become the network target (and back)."""

    xy_scale: float = TARGET_SCALE  # target = per-step (Δx, Δy) [m] × this (NavDP: 4: a step is at most 0.25 m)
    yaw_scale: float = 1.0 / math.pi  # target = per-step Δyaw [rad] × this (NavDP: 4, clips |Δyaw| > 0.25 rad)
    wrap_yaw: bool = True  # wrap Δyaw to (-π, π] before scaling (NavDP: no)

    def __post_init__(self) -> None:
        check_range(self, "xy_scale", 0.0, lo_open=True)
        check_range(self, "yaw_scale", 0.0, lo_open=True)

    def scale(self, like: torch.Tensor) -> torch.Tensor:
        """(3,) tensor of the per-component scales, dtype/device of ``like``."""
        return like.new_tensor([self.xy_scale, self.xy_scale, self.yaw_scale])


#: NavDP's convention (imported NavDP weights, the ``paper`` preset).
NAVDP_TARGET = TargetConfig(xy_scale=TARGET_SCALE, yaw_scale=TARGET_SCALE, wrap_yaw=False)
#: NavOL's cpu-small convention: yaw survives the encoding.
NAVOL_TARGET = TargetConfig()


def _check(x: torch.Tensor, name: str) -> None:
    if x.ndim < 2 or x.shape[-1] != 3:
        raise ValueError(f"{name} must be (..., K, 3), got {tuple(x.shape)}")


def trajectory_to_target(traj: torch.Tensor, cfg: TargetConfig = NAVDP_TARGET, clip: bool = True) -> torch.Tensor:
    """Network target of a trajectory.

    traj: (..., K, 3) float32 cumulative (x [m], y [m], yaw [rad]) in the base frame.
    Returns (..., K, 3) float32 per-step deltas × the scales of ``cfg`` (yaw deltas
    wrapped first when ``cfg.wrap_yaw``), clipped to [-1, 1] when ``clip``; the first
    delta is measured from the origin.
    """
    _check(traj, "traj")
    prev = torch.cat([torch.zeros_like(traj[..., :1, :]), traj[..., :-1, :]], dim=-2)
    delta = traj - prev
    if cfg.wrap_yaw:  # only steps beyond ±π are wrapped, so ±π (a clipped ±1 output) decodes and re-encodes exactly
        dyaw = delta[..., 2]
        far = dyaw.abs() > math.pi + 1e-3  # the margin absorbs float error of cumsum + diff
        dyaw = torch.where(far, torch.remainder(dyaw + math.pi, 2 * math.pi) - math.pi, dyaw)
        delta = torch.cat([delta[..., :2], dyaw[..., None]], dim=-1)
    target = delta * cfg.scale(delta)
    return target.clamp(-1.0, 1.0) if clip else target


def target_to_trajectory(target: torch.Tensor, cfg: TargetConfig = NAVDP_TARGET, clip: bool = True) -> torch.Tensor:
    """Trajectory of a network output (inverse of :func:`trajectory_to_target`).

    target: (..., K, 3) float32 scaled per-step deltas; clipped to [-1, 1] first when
    ``clip`` so every step respects the limit.
    Returns (..., K, 3) float32 cumulative (x [m], y [m], yaw [rad]), base frame (yaw
    accumulated, not wrapped).
    """
    _check(target, "target")
    if clip:
        target = target.clamp(-1.0, 1.0)
    return torch.cumsum(target / cfg.scale(target), dim=-2)
