"""Clearance rays: the robot body's free distance along each ray, on tiny scenes with known answers."""

import numpy as np
import pytest

from navol.errors import ConfigError, InputError
from navol.nav.clearance_rays import ClearanceRaysConfig, clearance_rays, ray_angles
from navol.nav.walkable import WalkableMap, WalkableMapConfig
from tests.nav.conftest import table_room


def test_ray_angles_right_to_left_and_all_round():
    np.testing.assert_allclose(ray_angles(ClearanceRaysConfig(3, 180.0)), np.deg2rad([-90, 0, 90]))
    np.testing.assert_allclose(ray_angles(ClearanceRaysConfig(4, 360.0)), np.deg2rad([-180, -90, 0, 90]))
    np.testing.assert_array_equal(ray_angles(ClearanceRaysConfig(1, 90.0)), [0.0])
    assert ray_angles(ClearanceRaysConfig(0)).shape == (0,)


def test_corridor_distances_to_the_walls_and_the_range_clip(corridor_map):
    # corridor 8 x 1.6 m, walls 0.1 m thick, agent radius 0.2: the centre is free for y in (0.3, 1.3)
    cfg = ClearanceRaysConfig(num_rays=3, fov_deg=180.0, max_range=3.0)
    tol = corridor_map.resolution
    d = clearance_rays(corridor_map, np.array([[4.0, 0.8, 0.0], [4.0, 0.8, np.pi / 2], [7.0, 0.5, 0.0]]), cfg)
    assert d.dtype == np.float32 and d.shape == (3, 3)
    np.testing.assert_allclose(d[0], [0.5, 3.0, 0.5], atol=tol)  # right wall, clipped length, left wall
    np.testing.assert_allclose(d[1], [3.0, 0.5, 3.0], atol=tol)  # turned left: the wall ahead, the length both ways
    np.testing.assert_allclose(d[2], [0.2, 0.7, 0.8], atol=tol)  # near the end: 0.7 m to go along x


def test_the_body_not_the_camera_a_table_stops_a_tall_robot_only():
    # a 2 x 2 m table (top 0.70-0.75 m) from x = 1.5; the ray at y = 2.5 passes between its legs
    scene = table_room()
    tall = WalkableMap.build(scene, 0, 0.2, 1.0, WalkableMapConfig())
    low = WalkableMap.build(scene, 0, 0.2, 0.5, WalkableMapConfig())
    cfg = ClearanceRaysConfig(num_rays=1, max_range=3.0)
    pose = np.array([[0.8, 2.5, 0.0]])
    np.testing.assert_allclose(clearance_rays(tall, pose, cfg), [[0.5]], atol=tall.resolution)  # to x = 1.3
    assert clearance_rays(low, pose, cfg)[0, 0] == pytest.approx(3.0)  # under the table top


def test_a_pose_that_is_not_free_has_zero_rays_and_bad_poses_are_refused(corridor_map):
    cfg = ClearanceRaysConfig(num_rays=5)
    d = clearance_rays(corridor_map, np.array([[4.0, 0.05, 0.0]]), cfg)  # inside the wall
    np.testing.assert_array_equal(d, np.zeros((1, 5), np.float32))
    with pytest.raises(InputError, match="poses"):
        clearance_rays(corridor_map, np.array([[4.0, np.nan, 0.0]]), cfg)
    with pytest.raises(InputError, match="poses"):
        clearance_rays(corridor_map, np.zeros((2, 2)), cfg)
    assert clearance_rays(corridor_map, np.zeros((0, 3)), cfg).shape == (0, 5)


def test_config_validation():
    with pytest.raises(ConfigError, match="num_rays"):
        ClearanceRaysConfig(num_rays=-1)
    with pytest.raises(ConfigError, match="fov_deg"):
        ClearanceRaysConfig(fov_deg=400.0)
    with pytest.raises(ConfigError, match="max_range"):
        ClearanceRaysConfig(max_range=0.0)
