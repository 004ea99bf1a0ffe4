import math

import numpy as np
import pytest

from navol.errors import ConfigError
from navol.sim.camera import (ANCHOR_FX, CameraConfig, Intrinsics, intrinsics_preset, mount_poses,
                              optical_ray_directions, world_rays)


def test_anchor_preset_matches_reference():
    k = intrinsics_preset("anchor")
    assert (k.width, k.height, k.cx, k.cy) == (640, 360, 320.0, 180.0)
    assert k.fx == k.fy == pytest.approx(ANCHOR_FX)
    assert k.hfov_deg == pytest.approx(67.76, abs=0.01)
    c = CameraConfig.preset("anchor").intrinsics
    assert c.fx == pytest.approx(476.6, abs=1e-6) and c.cy == 180.0


@pytest.mark.parametrize("name", ["cpu-64", "cpu-96", "cpu-128"])
def test_small_presets_keep_the_anchor_hfov(name):
    k = intrinsics_preset(name)
    assert k.hfov_deg == pytest.approx(intrinsics_preset("anchor").hfov_deg)
    assert k.width == k.height == int(name.split("-")[1])


def test_rays_have_unit_z_in_optical_frame_and_go_through_pixel_centres():
    k = Intrinsics(4, 2, 2.0, 2.0, 2.0, 1.0)
    d = optical_ray_directions(k)
    assert d.dtype == np.float32 and d.shape == (2, 4, 3)
    assert np.all(d[..., 2] == 1.0)
    # pixel (v=0, u=3): ((3.5 - 2) / 2, (0.5 - 1) / 2)
    assert d[0, 3, 0] == pytest.approx(0.75) and d[0, 3, 1] == pytest.approx(-0.25)


def test_world_rays_forward_is_base_x_and_down_is_minus_z():
    k = Intrinsics(3, 3, 1.0, 1.0, 1.5, 1.5)
    pose = mount_poses(np.array([[1.0, 2.0, 0.0]]), 0.5, 0.3, 0.0)
    o, d = world_rays(pose, k)
    assert o.dtype == np.float32 and d.dtype == np.float32
    np.testing.assert_allclose(o[0], [1.0, 2.0, 0.8], atol=1e-6)
    centre = d[0].reshape(3, 3, 3)[1, 1]
    np.testing.assert_allclose(centre, [1, 0, 0], atol=1e-6)      # optical z -> world +x
    np.testing.assert_allclose(d[0].reshape(3, 3, 3)[1, 0], [1, 1, 0], atol=1e-6)  # u left -> +y
    np.testing.assert_allclose(d[0].reshape(3, 3, 3)[0, 1], [1, 0, 1], atol=1e-6)  # v up -> +z
    # yaw +90 deg: forward becomes world +y
    o2, d2 = world_rays(mount_poses(np.array([[0, 0, math.pi / 2]]), 0.0, 0.3, 0.0), k)
    np.testing.assert_allclose(d2[0].reshape(3, 3, 3)[1, 1], [0, 1, 0], atol=1e-6)


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="CameraConfig.pitch_deg"):
        CameraConfig(pitch_deg=120.0)
    with pytest.raises(ConfigError, match="Intrinsics.fx"):
        Intrinsics(10, 10, 0.0, 1.0, 5, 5)
