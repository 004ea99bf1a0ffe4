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
