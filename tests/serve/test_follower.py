"""TrajectoryFollower: frame transforms at request time, tracking with latency, blending, served plans."""

from __future__ import annotations

import numpy as np
import pytest

from navol.geometry import base_to_world, world_to_base
from navol.serve.client import NativeClient
from navol.serve.follower import FollowerConfig, TrajectoryFollower, compose_pose
from navol.sim.robot import DiffDriveRobot, RobotConfig

from .conftest import INTR, frames

DT = RobotConfig().control_dt


class OpenSpace:
    """Collider with no obstacles."""

    def clearance(self, xy, env_ids):
        return np.full(len(xy), 10.0)


def arc(radius: float, k: int = 24, spacing: float = 0.25) -> np.ndarray:
    """(K, 3) cumulative (x, y, yaw) of a left arc from the origin."""
    s = spacing * np.arange(1, k + 1)
    return np.stack([radius * np.sin(s / radius), radius * (1 - np.cos(s / radius)), s / radius], -1)


def dist_to_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(M,) distance of points (M, 2) to a polyline (P, 2)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("mpk,pk->mp", p[:, None] - a[None], ab) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(proj - p[:, None], axis=-1).min(1)


def world_plan(traj: np.ndarray, pose: np.ndarray) -> np.ndarray:
    pts = np.concatenate([np.zeros((1, 2)), traj[:, :2]])
    return base_to_world(pts[None], pose[None])[0]


def test_compose_pose_and_request_time_frame():
    a, b = np.array([[1.0, 2.0, np.pi / 2]]), np.array([[1.0, 0.0, 0.1]])
    np.testing.assert_allclose(compose_pose(a, b), [[1.0, 3.0, np.pi / 2 + 0.1]], atol=1e-12)
    capture = np.array([0.5, -1.0, 0.7])
    traj = arc(3.0)
    f = TrajectoryFollower(1, FollowerConfig(plan_offset=(0.2, 0.0, 0.0)))
    f.set_plan(traj[None], capture[None], t=0.0)
    now = np.array([[1.2, -0.3, 1.1]])  # the robot moved while the plan was computed
    f.command(now, t=0.3)
    ref_world = base_to_world(f.last_reference, now)[0]
    frame = compose_pose(capture[None], np.array([[0.2, 0.0, 0.0]]))[0]  # camera 0.2 m ahead of the base
    assert dist_to_polyline(ref_world, world_plan(traj, frame)).max() < 1e-9


def drive(f: TrajectoryFollower, robot: DiffDriveRobot, steps: int, t0: float = 0.0, plans=None):
    """Step the robot with the follower's commands; plans(k, t, robot) may deliver a new plan."""
    path, cmds, t = [], [], t0
    for k in range(steps):
        if plans is not None:
            plans(k, t, robot)
        c = f.command(robot.poses.copy(), t)
        robot.step(c)
        t += DT
        path.append(robot.poses[0].copy())
        cmds.append(c[0].copy())
    return np.array(path), np.array(cmds)


def test_tracks_a_replanned_arc_with_latency():
    start = np.array([[1.0, 2.0, 0.5]])
    robot = DiffDriveRobot(1, RobotConfig(), OpenSpace())
    robot.reset([0], start)
    goal_world = world_plan(arc(2.0, 40), start[0])
    f = TrajectoryFollower(1)
    history = {}

    def plans(k, t, rob):
        history[k] = rob.poses[0].copy()
        if k % 4 == 0:  # a plan every 0.6 s, computed from the image taken 2 steps (0.3 s) earlier
            cap = history[max(0, k - 2)]
            local = world_to_base(goal_world[None], cap[None])[0]  # the path seen from the capture pose
            s = min(int(np.argmin(np.linalg.norm(goal_world - cap[:2], axis=1))) + 1, len(local) - 1)
            pts = local[s:s + 24]
            pts = np.concatenate([pts, np.repeat(pts[-1:], 24 - len(pts), 0)])  # pad at the end
            f.set_plan(np.concatenate([pts, np.zeros((24, 1))], 1)[None], cap[None], t)
    path, cmds = drive(f, robot, 150, plans=plans)
    dev = dist_to_polyline(path[:, :2], goal_world)
    assert dev.max() < 0.06, dev.max()
    assert np.linalg.norm(path[-1, :2] - goal_world[-1]) < 0.1
    assert cmds[:, 0].max() > 0.45  # drives at (almost) full speed on the way


def test_blending_smooths_a_plan_switch():
    jumps = {}
    for blend in (0.0, 0.6):
        robot = DiffDriveRobot(1, RobotConfig(), OpenSpace())
        robot.reset([0], np.zeros((1, 3)))
        f = TrajectoryFollower(1, FollowerConfig(blend_time=blend))
        straight = np.stack([0.25 * np.arange(1, 25), np.zeros(24), np.zeros(24)], -1)
        f.set_plan(straight[None], robot.poses.copy(), 0.0)

        def plans(k, t, rob):
            if k == 10:
                f.set_plan(arc(1.0)[None], rob.poses.copy(), t)  # a sharp left turn arrives
        _, cmds = drive(f, robot, 25, plans=plans)
        jumps[blend] = np.abs(np.diff(cmds[8:, 1])).max()
        assert cmds[-1, 1] > 0.3  # it does turn onto the new plan either way
    assert jumps[0.6] < 0.6 * jumps[0.0], jumps


def test_turn_in_place_and_stale_plans():
    f = TrajectoryFollower(2, FollowerConfig(max_plan_age=1.0))
    turn = np.zeros((2, 24, 3))
    turn[0, :, 2] = 0.1 * np.arange(1, 25)
    turn[1, :, 2] = -0.1 * np.arange(1, 25)
    f.set_plan(turn, np.zeros((2, 3)), 0.0)
    c = f.command(np.zeros((2, 3)), 0.1)
    assert np.all(c[:, 0] == 0) and c[0, 1] > 0.3 and c[1, 1] < -0.3
    assert np.all(f.command(np.zeros((2, 3)), 2.0) == 0)  # older than max_plan_age: stop
    with pytest.raises(Exception, match="trajectories"):
        f.set_plan(np.zeros((1, 24, 3)), np.zeros((1, 3)), 0.0)


def test_follows_a_served_trajectory(tmp_path):
    """The shipped policy, served on loopback, plans; the follower drives a robot along that plan.

    (An untrained policy's samples are random walks no diff-drive base can track exactly.)"""
    from pathlib import Path

    from navol.policy import load_checkpoint
    from navol.serve.server import ServerConfig, create_app
    from navol.serve.service import PolicyService, ServiceConfig
    from navol.serve.server import ServerThread

    policy, _ = load_checkpoint(Path(__file__).resolve().parents[2] / "checkpoints" / "cpu-small-v1")
    app = create_app(PolicyService(policy, ServiceConfig(num_samples=4, seed=0, torch_threads=0)),
                     ServerConfig(max_body_mb=4.0))
    with ServerThread(app) as st:
        client = NativeClient(st.url, session="follower")
        rgb, depth = frames(1, seed=4)
        depth[:] = 4.0  # an open view ahead
        reply = client.plan(rgb, depth, INTR, "point", [[3.0, 0.0]], seed=1, reset=[True])
        client.close()
    traj = np.asarray(reply.trajectory[0])
    length = float(np.linalg.norm(np.diff(np.concatenate([np.zeros((1, 3)), traj]), axis=0)[:, :2], axis=1).sum())
    assert length > 1.0
    capture = np.array([[2.0, 1.0, -0.4]])
    robot = DiffDriveRobot(1, RobotConfig(), OpenSpace())
    robot.reset([0], capture)
    f = TrajectoryFollower(1, FollowerConfig(max_plan_age=60.0))
    f.set_plan(traj[None], capture, 0.0)
    path, _ = drive(f, robot, int(1.5 * length / (0.5 * DT)) + 20)
    plan_world = world_plan(traj, capture[0])
    dev = dist_to_polyline(path[:, :2], plan_world)
    assert np.linalg.norm(path[-1, :2] - plan_world[-1]) < 0.2
    assert dev.mean() < 0.1
