"""NavDP's selection rules, as its server applies them (what the NavDP endpoints answer).

From InternRobotics/NavDP ``baselines/navdp/policy_network.py`` (``predict_*_action``) and
``policy_agent.py`` (``step_*``), for B envs × S candidates:

* **stay** (goal types point / image / pixel / mixed): a candidate whose last waypoint
  is within 0.5 m of the robot keeps only its yaw (x = y = 0).
* **no goal**: no stay rule; instead candidates shorter than 1 m get their critic
  value lowered by 10 (the returned ``all_values`` include the penalty).
* **best**: the highest critic value per env; NavDP also keeps the second best.
* **stop**: if the best value **of the whole batch** (``all_values.max()``) is below
  ``stop_threshold``, every env's plan becomes ``x = 0, y = sign(mean y)`` with the
  best candidate's yaw kept, the mean taken over the two best candidates of every
  env and every waypoint. NavDP's benchmark controller follows x, y and ignores yaw,
  so this drives the robot sideways-left or -right, i.e. makes it turn. ``scope="env"``
  applies the same test and mean per env instead (an option; NavDP has none).

NavOL's own rule (:meth:`navol.policy.NavPolicy.plan`, the native endpoint) tests each
env and turns in place in yaw (x = y = 0).
"""

from __future__ import annotations

import torch

__all__ = ["NAVDP_STAY_RADIUS", "NAVDP_NOGOAL_MIN_LENGTH", "NAVDP_NOGOAL_PENALTY", "STOP_SCOPES", "navdp_select"]

NAVDP_STAY_RADIUS = 0.5  # [m]
NAVDP_NOGOAL_MIN_LENGTH = 1.0  # [m]
NAVDP_NOGOAL_PENALTY = 10.0
STOP_SCOPES = ("batch", "env")


@torch.no_grad()
def navdp_select(cand: torch.Tensor, values: torch.Tensor, goal_type: str, stop_threshold: float,
                 scope: str = "batch"):
    """Apply NavDP's rules to sampled candidates.

    cand: (B, S, K, 3) float32 trajectories (base frame, cumulative x [m], y [m], yaw [rad]);
    values: (B, S) critic values; goal_type: "point" | "image" | "pixel" | "none" | "mix";
    scope: "batch" (NavDP) or "env". Returns (trajectory (B, K, 3), candidates (B, S, K, 3),
    values (B, S), best (B,) int64, stopped (B,) bool).
    """
    if scope not in STOP_SCOPES:
        raise ValueError(f"scope must be one of {STOP_SCOPES}, got {scope!r}")
    b, s = values.shape
    length = cand[:, :, -1, :2].norm(dim=-1)
    if goal_type == "none":
        values = values - NAVDP_NOGOAL_PENALTY * (length < NAVDP_NOGOAL_MIN_LENGTH).to(values.dtype)
    else:
        near = length < NAVDP_STAY_RADIUS
        cand = torch.where(near[..., None, None], cand * cand.new_tensor([0.0, 0.0, 1.0]), cand)
    order = (-values).argsort(dim=1)
    best = order[:, 0]
    rows = torch.arange(b, device=cand.device)
    traj = cand[rows, best]
    top_y = cand[rows[:, None], order[:, :2], :, 1]  # (B, min(2, S), K)
    if scope == "batch":
        stopped = (values.max() < stop_threshold).expand(b).clone()
        side = torch.sign(top_y.mean()).expand(b)
    else:
        stopped = values.max(dim=1).values < stop_threshold
        side = torch.sign(top_y.mean(dim=(1, 2)))
    stop_traj = traj.clone()
    stop_traj[:, :, 0] = 0.0
    stop_traj[:, :, 1] = side[:, None]
    traj = torch.where(stopped[:, None, None], stop_traj, traj)
    return traj, cand, values, best, stopped
