"""Compound stacking: levels at fixed spacing that never overlap, face_level, merged materials."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from navol.errors import SceneError
from navol.scenes import Material, Scene
from navol.scenes.compound import fit_spacing, stack_scenes, unstack
from navol.scenes.raycaster import RayCaster
from tests.conftest import make_room


def _three():
    a = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    b = make_room(size=4.0, wall_h=3.0)
    c = make_room(size=8.0, wall_h=2.2)
    return [a, b, c]


def test_levels_are_stacked_and_never_overlap():
    scenes = _three()
    s = stack_scenes(scenes, spacing=6.0, names=["a", "b", "c"])
    assert [lv.name for lv in s.levels] == ["a", "b", "c"]
    assert [lv.floor_z for lv in s.levels] == [0.0, 6.0, 12.0]
    for lo, hi in zip(s.levels[:-1], s.levels[1:]):
        assert lo.z_max < hi.z_min
    z = s.triangles()[:, :, 2]
    for i, (src, lv) in enumerate(zip(scenes, s.levels)):
        sel = s.face_level == i
        assert sel.sum() == src.num_triangles
        assert z[sel].min() >= lv.z_min - 1e-5 and z[sel].max() <= lv.z_max + 1e-5
        np.testing.assert_array_equal(s.face_colors[sel], src.face_colors)
        np.testing.assert_allclose(s.triangles()[sel] - [0, 0, 6.0 * i], src.triangles(), atol=1e-5)
        assert lv.bounds == src.levels[0].bounds
    meta = s.metadata["compound"]
    assert meta["spacing"] == 6.0
    assert [m["hash"] for m in meta["sources"]] == [x.content_hash() for x in scenes]


def test_materials_are_merged():
    a, b, _ = _three()
    odd = Material("wall", (10, 20, 30), kind="wall")  # same name, other colour
    b = dataclasses.replace(b, materials=[b.materials[0], odd], metadata={})
    s = stack_scenes([a, b], spacing=5.0, names=["a", "b"])
    names = [m.name for m in s.materials]
    assert names == ["floor", "wall", "box", "wall@b"]
    sel = s.face_level == 1
    assert set(np.asarray(names)[s.face_material[sel]]) == {"floor", "wall@b"}


def test_rays_of_one_level_stay_in_it():
    s = stack_scenes(_three(), spacing=6.0)
    rc = RayCaster.from_scene(s, num_threads=1)
    try:
        for i, lv in enumerate(s.levels):
            top = lv.z_max - 0.01
            hits = rc.cast(np.array([[1.0, 1.0, top]]), np.array([[0.0, 0.0, -1.0]]), tfar=top - lv.z_min)
            assert hits.hit[0] and s.face_level[hits.face[0]] == i
    finally:
        rc.close()


def test_too_tall_scene_is_named():
    a, b, _ = _three()
    tall = make_room(wall_h=7.0)
    with pytest.raises(SceneError, match="tall") as ei:
        stack_scenes([a, tall, b], spacing=5.0, names=["a", "tower", "b"], fit="error")
    assert ei.value.source == "tower"
    # each fits alone, but the second reaches 1 m below its floor into the first one's top
    low = dataclasses.replace(b, vertices=b.vertices - np.float32([0, 0, 1.0]))
    with pytest.raises(SceneError, match="overlap") as ei:
        stack_scenes([make_room(wall_h=4.0), low], spacing=5.0, names=["high", "low"], fit="error")
    assert ei.value.source == "high"


def test_scene_taller_than_the_spacing_grows_it():
    # the warehouse: 10.1 m tall, stacked at the default 10 m spacing with a 0.5 m gap
    a, b, _ = _three()
    tall = make_room(wall_h=10.1)
    s = stack_scenes([a, tall, b], spacing=10.0, names=["a", "warehouse", "b"])
    used = s.metadata["compound"]["spacing"]
    assert used == 11.0  # 10.15 m (floor slab included) + 0.5 m gap, rounded up to 0.5 m
    assert fit_spacing([a, tall, b], 10.0) == used and fit_spacing([a, b], 10.0) == 10.0
    assert [lv.floor_z for lv in s.levels] == pytest.approx([0.0, 11.0, 22.0])
    for lo, hi in zip(s.levels[:-1], s.levels[1:]):
        assert lo.z_max + 0.5 <= hi.z_min + 1e-6
    # below-floor parts count: the second scene reaching 1 m below its floor into the first one's top
    low = dataclasses.replace(b, vertices=b.vertices - np.float32([0, 0, 1.0]))
    s2 = stack_scenes([make_room(wall_h=4.0), low], spacing=5.0, names=["high", "low"])
    assert s2.metadata["compound"]["spacing"] == 6.0  # 4.0 + 1.0 + 0.5 = 5.5 -> 6.0 (+1e-6 rounds up)
    assert s2.levels[0].z_max + 0.5 <= s2.levels[1].z_min + 1e-6


def test_envs_over_a_tall_scene_stack_without_error():
    from navol.sim.env import NavEnv, NavEnvConfig

    scenes = [make_room(), make_room(wall_h=10.1)]
    env = NavEnv.from_scenes(scenes, NavEnvConfig(num_envs=2, render=False, expert_labels=False))
    assert env.scene.metadata["compound"]["spacing"] == 11.0 and len(env.scene.levels) == 2


def test_unstack_and_save_roundtrip(tmp_path):
    scenes = _three()
    s = stack_scenes(scenes, spacing=6.0, names=["a", "b", "c"])
    t = Scene.load(s.save(tmp_path / "stack.npz"))
    assert t.content_hash() == s.content_hash()
    u = unstack(t, "b")
    np.testing.assert_allclose(u.triangles(), scenes[1].triangles(), atol=1e-5)
    assert u.materials == scenes[1].materials and u.levels[0].floor_z == pytest.approx(0.0)
    assert u.metadata == scenes[1].metadata
