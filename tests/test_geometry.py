import numpy as np
import pytest

from navol.geometry import base_to_world, camera_pose, se2_matrix, wrap_angle, world_to_base


def test_wrap_angle_range():
    a = np.linspace(-10, 10, 1001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-9)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)
    assert wrap_angle(np.pi) == pytest.approx(np.pi)


def test_goal_on_left_of_robot_facing_north():
    poses = np.array([[1.0, 2.0, np.pi / 2]])
    goal = np.array([[[0.0, 2.0]]])  # world -x is the left of a robot facing +y
    b = world_to_base(goal, poses)
    np.testing.assert_allclose(b[0, 0], [0.0, 1.0], atol=1e-12)


def test_base_world_roundtrip(rng):
    poses = rng.uniform(-5, 5, (7, 3))
    pts = rng.uniform(-3, 3, (7, 11, 2))
    np.testing.assert_allclose(base_to_world(world_to_base(pts, poses), poses), pts, atol=1e-12)
    m = se2_matrix(poses)
    hom = np.concatenate([pts, np.ones((7, 11, 1))], -1)
    np.testing.assert_allclose(np.einsum("nij,nkj->nki", m, hom)[..., :2], base_to_world(pts, poses))


def test_camera_pose_conventions():
    t = camera_pose(np.array([[0.0, 0.0, 0.0]]), 0.0, 0.5, np.deg2rad(-20))[0]
    forward = t[:3, 2]  # optical z
    assert forward[0] > 0.9 and forward[2] < 0  # looks forward (+x) and down
    np.testing.assert_allclose(t[:3, 3], [0, 0, 0.5])
    right = t[:3, 0]
    np.testing.assert_allclose(right, [0, -1, 0], atol=1e-12)  # u right = base -y
    down = t[:3, 1]
    assert down[2] < 0
