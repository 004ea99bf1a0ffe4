"""Projection of base-frame trajectories into the ego image and the critic-coloured overlay."""

from __future__ import annotations

import numpy as np

from navol.sim.camera import Intrinsics, mount_poses
from navol.sim.renderer import Renderer
from navol.viz.overlay import occluded, overlay_trajectories, project_floor_points, value_colors
from tests.conftest import make_room

INTR = Intrinsics.from_hfov(64, 48)


def test_projection_matches_the_renderer():
    """A floor point projected to a pixel has the z-depth the renderer reports at that pixel."""
    scene = make_room(8.0)
    pose, h, pitch = np.array([[1.0, 4.0, 0.3]]), 0.7, np.radians(-25.0)
    _, depth = Renderer(scene).render(mount_poses(pose, 0.0, h, pitch), INTR, [0])
    pts = np.array([[1.2, 0.0], [2.0, 0.4], [2.5, -0.6], [1.5, 0.5]])  # base frame, on the floor
    uv, vis, z = project_floor_points(pts, INTR, h, pitch)
    assert vis.all()
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < INTR.width) & (uv[:, 1] >= 0) & (uv[:, 1] < INTR.height)
    assert inside.all(), uv
    d = depth[0, uv[:, 1].astype(int), uv[:, 0].astype(int)]
    np.testing.assert_allclose(d, z, rtol=0.06)
    # left of the robot (y > 0) is left in the image (small u); farther is higher (smaller v)
    assert uv[1, 0] < uv[2, 0] and uv[1, 1] < uv[0, 1]
    behind = project_floor_points(np.array([[-1.0, 0.0]]), INTR, h, pitch)[1]
    assert not behind[0]


def test_occlusion_and_colours():
    depth = np.full((48, 64), 2.0)
    uv = np.array([[10.0, 10.0], [10.0, 10.0], [100.0, 10.0]])
    assert occluded(uv, np.array([3.0, 1.5, 9.0]), depth).tolist() == [True, False, False]
    c = value_colors(np.array([-2.0, 0.0, -1.0]))
    assert c[1, 1] > c[1, 0] and c[0, 0] > c[0, 1]  # max green, min red
    assert value_colors(np.array([np.nan, np.nan])).shape == (2, 3)


def test_overlay_draws_candidates_in_value_colours():
    rgb = np.full((48, 64, 3), 40, np.uint8)
    s = 0.25 * np.arange(1, 25)
    fan = np.stack([np.stack([s * np.cos(a), s * np.sin(a), np.full(24, a)], -1) for a in (-0.4, 0.0, 0.4)])
    img = overlay_trajectories(rgb, fan, np.array([-1.0, 0.0, -0.5]), INTR, 0.5, np.radians(-20), best=1, scale=3)
    assert img.shape == (144, 192, 3) and img.dtype == np.uint8
    changed = np.any(img != 40, axis=-1)
    assert 0.01 < changed.mean() < 0.5
    green = (img[..., 1].astype(int) > img[..., 0].astype(int) + 50) & (img[..., 1] > img[..., 2])
    assert green[:, 80:112].sum() > 20  # the best (straight, highest value) line is green, in the middle
    white = np.all(img > 240, axis=-1)
    assert white.sum() > 20  # its outline
