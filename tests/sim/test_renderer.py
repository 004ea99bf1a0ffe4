import math

import numpy as np
import pytest

from navol.errors import ConfigError, InputError
from navol.scenes import Level, Material, MeshBuilder
from navol.sim.camera import Intrinsics, mount_poses
from navol.sim.renderer import Renderer, RendererConfig
from navol.sim.shading import Lighting, pattern_mix

GREY = Material("grey", (128, 128, 128), kind="wall")
RED = Material("red", (200, 20, 20), kind="furniture")


def wall_scene(dist: float = 3.0):
    """A large wall whose face x = dist looks back at the origin."""
    b = MeshBuilder()
    b.add_box((dist, -20, -20), (dist + 0.2, 20, 20), GREY)
    return b.build()


def test_wall_z_depth_is_exact_at_every_pixel():
    k = Intrinsics.from_hfov(32, 24, 90.0)
    r = Renderer(wall_scene(3.0), RendererConfig(max_depth=10.0))
    rgb, depth = r.render(mount_poses(np.array([[0.0, 0.0, 0.0]]), 0.0, 0.5, 0.0), k, [0])
    assert depth.shape == (1, 24, 32) and depth.dtype == np.float32
    assert rgb.shape == (1, 24, 32, 3) and rgb.dtype == np.uint8
    # z-depth, not ray length: identical at the corners and the centre
    np.testing.assert_allclose(depth, 3.0, atol=2e-6)


def test_yaw_frames_wall_seen_when_facing_it_only():
    k = Intrinsics.from_hfov(16, 16, 60.0)
    r = Renderer(wall_scene(3.0), RendererConfig(max_depth=10.0))
    poses = np.array([[0, 0, 0.0], [0, 0, math.pi], [0.0, -1.0, math.pi / 4]])
    _, depth = r.render(mount_poses(poses, 0.0, 0.5, 0.0), k, [0, 0, 0])
    assert np.all(depth[0] > 0) and np.all(depth[1] == 0)
    # 45 deg yaw: the z-depth of the wall grows from left (u small, +y side) to right
    assert np.all(depth[2][:, 0] > depth[2][:, -1])


def test_object_on_the_left_appears_left_of_centre():
    b = MeshBuilder()
    b.add_box((-20, -20, -0.1), (20, 20, 0.0), GREY)
    b.add_box((3.0, 1.0, 0.0), (3.5, 1.5, 1.0), RED)  # ahead and to the left (+y)
    r = Renderer(b.build())
    k = Intrinsics.from_hfov(64, 64, 90.0)
    rgb, _ = r.render(mount_poses(np.zeros((1, 3)), 0.0, 0.5, 0.0), k, [0])
    red = (rgb[0, ..., 0] > 2 * rgb[0, ..., 1].astype(int) + 10)
    cols = np.nonzero(red.any(axis=0))[0]
    assert cols.size > 0 and cols.max() < 32


@pytest.mark.parametrize("pitch_deg", [-10.0, -25.0])
def test_pitch_down_puts_floor_edge_at_predicted_row(pitch_deg):
    d_edge, h = 4.0, 0.8
    b = MeshBuilder()
    b.add_box((-1.0, -30, -0.1), (d_edge, 30, 0.0), GREY)  # floor ends at x = d_edge
    r = Renderer(b.build(), RendererConfig(max_depth=50.0))
    k = Intrinsics.from_hfov(40, 60, 70.0)
    p = math.radians(pitch_deg)
    _, depth = r.render(mount_poses(np.zeros((1, 3)), 0.0, h, p), k, [0])
    v_edge = k.cy + k.fy * math.tan(math.atan2(h, d_edge) + p)
    first_floor_row = int(np.floor(v_edge - 0.5)) + 1   # first row whose centre lies below the edge
    rows_hit = depth[0] > 0
    assert rows_hit[first_floor_row:].all() and not rows_hit[:first_floor_row].any()


def test_depth_range_and_misses_are_zero():
    k = Intrinsics.from_hfov(8, 8, 60.0)
    r = Renderer(wall_scene(3.0), RendererConfig(min_depth=0.1, max_depth=2.0))
    rgb, depth = r.render(mount_poses(np.zeros((2, 3)), 0.0, 0.5, 0.0), k, [0, 0])
    assert np.all(depth == 0)                     # beyond max_depth
    assert np.all(rgb[0] > 0)                     # but RGB still sees the wall (max_range)


def test_other_levels_are_never_visible(two_levels):
    k = Intrinsics.from_hfov(48, 48, 90.0)
    r = Renderer(two_levels)
    rng = np.random.default_rng(1)
    n = 24
    poses = np.stack([rng.uniform(1, 7, n), rng.uniform(1, 7, n), rng.uniform(-np.pi, np.pi, n)], 1)
    lv = np.repeat([0, 1], n // 2)
    floor = np.array([0.0, 3.5])[lv]
    pitch = np.radians(np.where(np.arange(n) % 2 == 0, 60.0, -60.0))  # look up and down
    cp = mount_poses(poses, floor, 1.0, pitch)
    rc = r.cast(cp, k, lv)
    hit = rc.face >= 0
    face_level = two_levels.face_level[np.where(hit, rc.face, 0)]
    assert np.all(face_level[hit] == np.repeat(lv, 48 * 48).reshape(n, -1)[hit])
    # the test can fail: without the slab limits these rays do reach the other level
    o = np.repeat(rc.origins, rc.dirs.shape[1], axis=0)
    raw = r._caster.cast(o, rc.dirs.reshape(-1, 3)).face.reshape(n, -1)
    raw_level = two_levels.face_level[np.where(raw >= 0, raw, 0)]
    assert np.any((raw >= 0) & (raw_level != lv[:, None]))


def test_lighting_changes_rgb_not_depth_and_tint_scales_colour(furnished):
    k = Intrinsics.from_hfov(24, 24)
    r = Renderer(furnished)
    cp = mount_poses(np.array([[1.0, 1.0, 0.7], [1.0, 1.0, 0.7]]), 0.0, 0.5, -0.2)
    dim = Lighting(np.tile([0, 0, 1.0], (2, 1)), [0.0, 0.0], [0.2, 0.2])
    bright = Lighting(np.tile([0, 0, 1.0], (2, 1)), [0.8, 0.8], [0.2, 0.2])
    rgb_d, dep_d = r.render(cp, k, [0, 0], dim)
    rgb_b, dep_b = r.render(cp, k, [0, 0], bright)
    np.testing.assert_array_equal(dep_d, dep_b)
    assert rgb_b.astype(int).sum() > rgb_d.astype(int).sum()
    tint = np.ones((2, len(furnished.materials), 3), np.float32)
    tint[1] = 0.5
    rgb_t, _ = r.render(cp, k, [0, 0], dim, tint)
    np.testing.assert_array_equal(rgb_t[0], rgb_d[0])
    np.testing.assert_allclose(rgb_t[1].astype(float), rgb_d[1] * 0.5, atol=1.01)


def test_patterns_are_in_unit_range_and_vary():
    rng = np.random.default_rng(0)
    u, v, w = (rng.uniform(-5, 5, 2000).astype(np.float32) for _ in range(3))
    for name in ("stripes", "checker", "grid", "noise", "wood"):
        m = pattern_mix(name, u, v, w)
        assert m.dtype == np.float32 and m.min() >= 0 and m.max() <= 1 and m.std() > 0.05, name
    assert np.all(pattern_mix("solid", u, v, w) == 0)


def test_misuse_raises():
    r = Renderer(wall_scene())
    k = Intrinsics.from_hfov(4, 4)
    with pytest.raises(InputError, match="cam_poses"):
        r.render(np.eye(4), k, [0])
    with pytest.raises(InputError, match="level_ids"):
        r.render(np.eye(4)[None], k, [3])
    with pytest.raises(ConfigError, match="RendererConfig.backend"):
        RendererConfig(backend="opengl")


def test_warp_backend_matches_embree(generated):
    k = Intrinsics.from_hfov(32, 32)
    rng = np.random.default_rng(2)
    n = 6
    x0, y0, x1, y1 = generated.levels[0].bounds
    poses = np.stack([rng.uniform(x0 + 1, x1 - 1, n), rng.uniform(y0 + 1, y1 - 1, n), rng.uniform(-np.pi, np.pi, n)], 1)
    cp = mount_poses(poses, 0.0, rng.uniform(0.25, 1.25, n), np.radians(rng.uniform(-30, 0, n)))
    light = Lighting.sample(rng, n)
    r_e, r_w = Renderer(generated), Renderer(generated, RendererConfig(backend="warp"))
    rgb_e, dep_e = r_e.render(cp, k, np.zeros(n, int), light)
    rgb_w, dep_w = r_w.render(cp, k, np.zeros(n, int), light)
    assert (dep_e > 0).mean() > 0.5
    both = (dep_e > 0) & (dep_w > 0)
    assert np.mean(both == (dep_e > 0)) > 0.999           # same pixels hit (edges may differ)
    assert np.abs(dep_e - dep_w)[both].max() < 1e-4
    # Same triangle -> same colour. Where the BVHs pick different triangles, they are coplanar
    # overlapping faces (a tie in t: z-fighting in the scene), never a different surface.
    fe, fw = r_e.cast(cp, k, np.zeros(n, int)).face, r_w.cast(cp, k, np.zeros(n, int)).face
    same = (fe == fw).reshape(n, 32, 32)
    assert same.mean() > 0.95
    assert np.mean(np.abs(rgb_e.astype(int) - rgb_w.astype(int))[same] > 1) < 0.002


def test_cameras_are_split_over_threads_with_identical_images(furnished):
    cfg1, cfg2 = RendererConfig(num_threads=1), RendererConfig(num_threads=2)
    r1, r2 = Renderer(furnished, cfg1), Renderer(furnished, cfg2)
    k = Intrinsics.from_hfov(16, 16, 70.0)
    # 6 cameras of 256 rays fit one 64 k-ray chunk: two threads still get one chunk each
    assert r2._chunks(6, 256) == [(0, 3), (3, 6)] and r1._chunks(6, 256) == [(0, 6)]
    poses = np.stack([np.linspace(1, 7, 6), np.full(6, 3.0), np.linspace(-3, 3, 6)], 1)
    cams = mount_poses(poses, 0.0, 0.5, -0.2)
    (a, da), (b, db) = r1.render(cams, k, np.zeros(6, int)), r2.render(cams, k, np.zeros(6, int))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(da, db)
    r1.close()
    r2.close()
