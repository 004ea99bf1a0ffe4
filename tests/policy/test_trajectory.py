import math

import torch

from navol.policy.trajectory import target_to_trajectory, trajectory_to_target


def test_round_trip_and_convention():
    g = torch.Generator().manual_seed(0)
    target = torch.rand((5, 24, 3), generator=g) * 2 - 1
    traj = target_to_trajectory(target)
    # cumulative, first waypoint is the first step ahead (not the origin)
    assert torch.allclose(traj[:, 0], target[:, 0] / 4)
    assert torch.allclose(trajectory_to_target(traj), target, atol=1e-6)


def test_clip_limits_each_step_to_quarter_metre():
    straight = torch.zeros(1, 24, 3)
    straight[0, :, 0] = torch.arange(1, 25) * 0.5  # 0.5 m steps: too long
    target = trajectory_to_target(straight)
    assert target.max() == 1.0
    back = target_to_trajectory(torch.full((1, 24, 3), 7.0))
    steps = torch.diff(torch.cat([torch.zeros(1, 1, 3), back], 1), dim=1)
    assert torch.all(steps.abs() <= 0.25 + 1e-6)
    assert math.isclose(float(back[0, -1, 0]), 6.0, rel_tol=1e-6)


def _expert_like(n: int = 64, seed: int = 0) -> torch.Tensor:
    """Paths like the expert's: 0.25 m steps whose heading turns, incl. sharp corners and
    first waypoints far off the robot's heading (yaw = path tangent, wrapped)."""
    g = torch.Generator().manual_seed(seed)
    turn = (torch.rand((n, 24), generator=g) - 0.5) * 0.6
    corner = torch.rand((n, 24), generator=g) < 0.1
    turn = torch.where(corner, (torch.rand((n, 24), generator=g) - 0.5) * 3.0, turn)
    turn[:, 0] = (torch.rand(n, generator=g) - 0.5) * 2 * math.pi * 0.95  # first step up to ±171°
    heading = torch.cumsum(turn, dim=1)
    xy = torch.cumsum(0.25 * torch.stack([heading.cos(), heading.sin()], -1), dim=1)
    yaw = torch.remainder(heading + math.pi, 2 * math.pi) - math.pi
    return torch.cat([xy, yaw[..., None]], -1)


def test_navol_target_round_trips_expert_labels_yaw_included():
    from navol.policy.trajectory import NAVOL_TARGET
    traj = _expert_like()
    back = target_to_trajectory(trajectory_to_target(traj, NAVOL_TARGET), NAVOL_TARGET)
    assert (back[..., :2] - traj[..., :2]).abs().max() < 1e-3  # 1 mm
    dyaw = torch.remainder(back[..., 2] - traj[..., 2] + math.pi, 2 * math.pi) - math.pi
    assert dyaw.abs().max() < 0.01  # 0.01 rad
    assert trajectory_to_target(traj, NAVOL_TARGET).abs().max() <= 1.0


def test_navdp_target_clips_the_yaw_of_the_same_labels():
    """NavDP's ×4 yaw scale clips any yaw step above 0.25 rad (kept for imported NavDP weights)."""
    from navol.policy.trajectory import NAVDP_TARGET
    traj = _expert_like()
    back = target_to_trajectory(trajectory_to_target(traj, NAVDP_TARGET), NAVDP_TARGET)
    dyaw = torch.remainder(back[..., 2] - traj[..., 2] + math.pi, 2 * math.pi) - math.pi
    assert dyaw.abs().max() > 0.5
    assert (back[..., :2] - traj[..., :2]).abs().max() < 1e-3  # x, y survive both encodings


def test_navol_target_network_outputs_round_trip_including_clipped_yaw():
    """Sampled targets (clipped to ±1) decode and re-encode to themselves: the critic scores what was sampled."""
    from navol.policy.trajectory import NAVOL_TARGET
    g = torch.Generator().manual_seed(1)
    x = (torch.rand((16, 24, 3), generator=g) * 2.4 - 1.2).clamp(-1.0, 1.0)  # many exact ±1
    back = trajectory_to_target(target_to_trajectory(x, NAVOL_TARGET), NAVOL_TARGET)
    assert (back - x).abs().max() < 1e-4
