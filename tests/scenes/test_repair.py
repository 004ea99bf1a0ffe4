"""Repair: degenerate/duplicate faces, vertex merge, winding/normals, floor at z = 0, scale sanity."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from navol.errors import ConfigError, SceneError
from navol.scenes import Level, Material, MeshBuilder, Scene
from navol.scenes.compound import stack_scenes
from navol.scenes.repair import RepairConfig, detect_floor, orient_faces, repair_scene, suggest_scale
from tests.conftest import make_room


def _with(scene: Scene, **kw) -> Scene:
    return dataclasses.replace(scene, metadata=dict(scene.metadata), **kw)


def _add_faces(scene: Scene, faces: np.ndarray) -> Scene:
    k = len(faces)
    return _with(scene, faces=np.concatenate([scene.faces, faces]),
                 face_material=np.concatenate([scene.face_material, np.zeros(k, np.int32)]),
                 face_colors=np.concatenate([scene.face_colors, np.zeros((k, 3), np.uint8)]),
                 face_level=np.concatenate([scene.face_level, np.zeros(k, np.int16)]))


def _volume(v, f):
    t = v[f].astype(np.float64)
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


def test_clean_room_is_unchanged_but_for_merging():
    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    s, rep = repair_scene(room, "room")
    assert (rep.degenerate_faces, rep.duplicate_faces, rep.flipped_faces) == (0, 0, 0)
    assert rep.faces_out == room.num_triangles and rep.scale_suggested == 1.0
    assert rep.floor_z == [0.0] and rep.z_shift == 0.0 and s.levels[0].floor_z == 0.0
    np.testing.assert_allclose(s.bounds, room.bounds)
    assert json.loads(json.dumps(rep.to_dict()))["faces_in"] == room.num_triangles
    assert s.metadata["repair"]["faces_out"] == rep.faces_out


def test_degenerate_and_duplicate_faces_are_counted_and_removed():
    room = make_room()
    f = room.faces
    extra = np.array([
        [f[0, 0], f[0, 0], f[0, 1]],  # repeated vertex
        [0, 1, 1],  # repeated vertex
        f[3], f[3][::-1], f[7][[1, 2, 0]],  # duplicates: same, reversed, rotated
    ], np.int32)
    # a zero-area sliver: three collinear new vertices
    v = np.concatenate([room.vertices, np.float32([[1, 1, 1], [2, 1, 1], [3, 1, 1]])])
    n = len(room.vertices)
    bad = _add_faces(_with(room, vertices=v), np.concatenate([extra, [[n, n + 1, n + 2]]]).astype(np.int32))
    s, rep = repair_scene(bad, "bad")
    assert rep.degenerate_faces == 3 and rep.duplicate_faces == 3
    assert rep.faces_in == room.num_triangles + 6 and rep.faces_out == room.num_triangles
    assert s.num_triangles == room.num_triangles and len(s.vertices) == rep.vertices_out


def test_near_duplicate_vertices_merge():
    b = MeshBuilder()
    b.add_box((0, 0, -0.1), (4, 4, 0), Material("floor", kind="floor"))
    s0 = b.build()
    v = s0.vertices[s0.faces].reshape(-1, 3) + np.float32(1e-7)  # every face with its own corners
    soup = Scene(v, np.arange(len(v)).reshape(-1, 3), s0.face_material, s0.face_colors, s0.face_level,
                 s0.materials, s0.levels)
    s, rep = repair_scene(soup, "soup")
    assert rep.merged_vertices == len(v) - 8 and len(s.vertices) == 8
    assert rep.closed_bodies == 1 and rep.flipped_faces == 0


def test_flipped_faces_are_turned_outward():
    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    box = slice(room.num_triangles - 12, room.num_triangles)
    f = room.faces.copy()
    f[[60, 63, 66]] = f[[60, 63, 66]][:, ::-1]  # three faces of the box inverted
    s, rep = repair_scene(_with(room, faces=f), "flipped")
    assert rep.flipped_faces == 3
    np.testing.assert_array_equal(s.face_normals(), repair_scene(room, "ok")[0].face_normals())
    # a fully inverted closed box (negative volume) is turned inside out again
    g = room.faces.copy()
    g[box] = g[box][:, ::-1]
    s2, rep2 = repair_scene(_with(room, faces=g), "inverted")
    assert rep2.flipped_faces == 12
    assert _volume(s2.vertices, s2.faces[box]) > 0


def test_open_body_keeps_majority_orientation():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 5, 2], [1, 4, 5]])  # four up-facing triangles of a strip
    f[2] = f[2][::-1]
    flip, closed, open_ = orient_faces(v, f)
    assert flip.tolist() == [False, False, True, False] and (closed, open_) == (0, 1)


def test_floor_shifted_to_zero_and_level_updated():
    room = make_room(boxes=[((1, 1, 0), (5, 5, 0.75))])  # a big table top must not win over the floor
    up = _with(room, vertices=room.vertices + np.float32([0, 0, 1.3]),
               levels=[Level("0", 1.3, 1.25, 3.8, (0, 0, 6, 6))])
    s, rep = repair_scene(up, "raised")
    assert rep.floor_z[0] == pytest.approx(1.3, abs=1e-6) and rep.z_shift == pytest.approx(-1.3, abs=1e-6)
    lv = s.levels[0]
    assert lv.floor_z == 0.0 and lv.z_min == pytest.approx(-0.05, abs=1e-5) and lv.z_max == pytest.approx(2.5)
    assert s.bounds[0][2] == pytest.approx(-0.05, abs=1e-5)
    keep, _ = repair_scene(up, "raised", RepairConfig(floor_to_zero=False))
    assert keep.levels[0].floor_z == pytest.approx(1.3, abs=1e-6)


def test_detect_floor_ignores_down_facing_and_small_surfaces():
    room = make_room()
    assert detect_floor(room.vertices.astype(float), room.faces) == pytest.approx(0.0)
    tiny = MeshBuilder()
    tiny.add_box((0, 0, 0), (0.5, 0.5, 0.1), Material("x"))  # 0.25 m^2 top < min_floor_area
    s = tiny.build()
    assert detect_floor(s.vertices.astype(float), s.faces) is None


def test_multi_level_floors_are_detected_per_level():
    stack = stack_scenes([make_room(), make_room(size=4)], spacing=5.0, names=["a", "b"])
    raised = _with(stack, vertices=stack.vertices + np.float32([0, 0, 0.4]),
                   levels=[dataclasses.replace(lv, floor_z=lv.floor_z + 0.4, z_min=lv.z_min + 0.4,
                                               z_max=lv.z_max + 0.4) for lv in stack.levels])
    s, rep = repair_scene(raised, "stack")
    assert rep.floor_z == pytest.approx([0.4, 5.4], abs=1e-5)
    assert [lv.floor_z for lv in s.levels] == pytest.approx([0.0, 5.0], abs=1e-5)


@pytest.mark.parametrize("factor,expected", [(100.0, 0.01), (1000.0, 0.001), (1.0, 1.0), (0.01, 100.0)])
def test_scale_sanity(factor, expected):
    room = make_room()
    s = _with(room, vertices=room.vertices * np.float32(factor))
    assert suggest_scale(s.vertices) == pytest.approx(expected)
    fixed, rep = repair_scene(s, "units", RepairConfig(auto_scale=True))
    assert rep.scale_suggested == pytest.approx(expected)
    np.testing.assert_allclose(fixed.bounds, room.bounds, rtol=1e-4, atol=1e-5)


def test_scale_reported_not_applied_by_default():
    room = make_room(size=5.0, wall_h=2.6)
    cm = _with(room, vertices=room.vertices * np.float32(100))
    s, rep = repair_scene(cm, "cm.glb")
    assert rep.scale_suggested == pytest.approx(0.01) and rep.scale_applied == 1.0
    assert any("0.01" in m for m in rep.messages)
    assert s.bounds[1][0] == pytest.approx(500.0)  # left in centimetres, floor still found (at 0)
    assert rep.floor_z == [0.0]


def test_indoor_sizes_are_not_flagged():
    for size, h in ((2.0, 2.4), (25.0, 3.0), (60.0, 4.0)):
        assert suggest_scale(make_room(size=size, wall_h=h).vertices) == 1.0


def test_missing_floor_is_an_error_naming_the_source():
    b = MeshBuilder()
    b.add_box((0, 0, 0), (5, 0.1, 2.5), Material("wall", kind="wall"))
    b.add_box((0, 0, 0), (0.1, 5, 2.5), Material("wall", kind="wall"))
    walls = b.build()
    with pytest.raises(SceneError, match="no floor found") as ei:
        repair_scene(walls, "walls_only.obj")
    assert ei.value.source == "walls_only.obj"
    s, rep = repair_scene(walls, "walls_only.obj", RepairConfig(require_floor=False))
    assert rep.floor_z == [None] and rep.messages and rep.z_shift == 0.0


def test_all_degenerate_is_an_error_and_config_validation():
    v = np.float32([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    s = Scene(v, [[0, 1, 2]], [0], [[0, 0, 0]], [0], [Material("m")], [Level("0", 0, 0, 0, (0, 0, 2, 0))])
    with pytest.raises(SceneError, match="degenerate"):
        repair_scene(s, "line.ply")
    with pytest.raises(ConfigError, match="RepairConfig.floor_bin"):
        RepairConfig(floor_bin=0.0)


# ----------------------------------------------------------- real-data failure classes (issue 23)
CEIL = Material("ceiling", kind="ceiling")


def _plane(b: MeshBuilder, lo, hi, z: float, mat: Material, up: bool = True) -> None:
    """A one-sided horizontal rectangle at height z facing up (or down)."""
    v = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    b.add_mesh(v, f if up else f[:, ::-1], mat)


def _walled(b: MeshBuilder, size: float, z0: float, z1: float) -> None:
    for lo, hi in (((0, 0), (size, 0.1)), ((0, size - 0.1), (size, size)), ((0, 0), (0.1, size)),
                   ((size - 0.1, 0), (size, size))):
        b.add_box((lo[0], lo[1], z0), (hi[0], hi[1], z1), Material("wall", kind="wall"))


def _raw(b: MeshBuilder) -> Scene:
    """A built scene as an importer leaves it: one level whose floor is its lowest point."""
    s = b.build()
    lo, hi = s.bounds
    return _with(s, levels=[Level("0", float(lo[2]), float(lo[2]), float(hi[2]),
                                  (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))])


def test_floor_under_a_ceiling_and_geometry_below_is_found():
    # the hospital: a floor slab top at 1.0, walls from 3 m below the floor to a one-sided
    # down-facing ceiling 3 m above it, a stray box and slab far below
    b = MeshBuilder()
    b.add_box((0, 0, 0.9), (20, 20, 1.0), Material("floor", kind="floor"))
    _walled(b, 20, -2.0, 4.0)
    _plane(b, (0, 0), (20, 20), 4.0, CEIL, up=False)
    b.add_box((3, 3, -2.0), (5, 5, -1.8), Material("stray"))  # 4 m^2 facing up, 2.8 m below the floor
    b.add_box((8, 8, -2.0), (9, 9, 0.0), Material("stray"))
    s, rep = repair_scene(_raw(b), "hospital.glb")
    assert rep.floor_z[0] == pytest.approx(1.0, abs=1e-5) and rep.z_shift == pytest.approx(-1.0, abs=1e-5)
    assert len(s.levels) == 1 and s.levels[0].floor_z == 0.0
    assert rep.peaks[0][0][0] == pytest.approx(1.0, abs=1e-4)  # the largest peak is the floor


def _noisy_plane(b: MeshBuilder, size: tuple[float, float], noise: float, seed: int = 0) -> None:
    """A scanned floor: a 0.3 m grid over [0, size] with z noise U(-noise, noise) per vertex."""
    nx, ny = int(round(size[0] / 0.3)), int(round(size[1] / 0.3))
    xx, yy = np.meshgrid(np.linspace(0, size[0], nx + 1), np.linspace(0, size[1], ny + 1), indexing="ij")
    z = np.random.default_rng(seed).uniform(-noise, noise, xx.shape)
    v = np.stack([xx, yy, z], -1).reshape(-1, 3)
    k = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)[:-1, :-1].ravel()
    f = np.concatenate([np.stack([k, k + ny + 1, k + ny + 2], 1), np.stack([k, k + ny + 2, k + 1], 1)])
    b.add_mesh(v, f, Material("floor", kind="floor"))


def test_partial_floor_beside_a_large_table_is_not_the_table():
    # a scan: 30 % of a 6 x 6 m floor survived (10.8 m^2, noisy: its area spreads over several height
    # bins), a 3.4 x 2.5 m table (8.5 m^2, flat: one bin) at 0.73 m on legs
    b = MeshBuilder()
    _noisy_plane(b, (6, 1.8), 0.08)
    b.add_box((1.3, 2.4, 0.70), (4.7, 4.9, 0.73), Material("table", kind="furniture"))
    for x, y in ((1.6, 2.6), (4.3, 2.6), (1.6, 4.7), (4.3, 4.7)):
        b.add_box((x, y, 0.0), (x + 0.1, y + 0.1, 0.70), Material("leg", kind="furniture"))
    _walled(b, 6, 0.0, 2.5)
    s, rep = repair_scene(_raw(b), "scan.ply")
    assert rep.peaks[0][0][0] == pytest.approx(0.73, abs=1e-4)  # the table is the largest single peak
    assert rep.floor_z[0] == pytest.approx(0.0, abs=0.02) and rep.z_shift == pytest.approx(-rep.floor_z[0])
    assert detect_floor(s.vertices.astype(float), s.faces) == pytest.approx(0.0, abs=1e-6)


def test_table_holding_more_area_than_a_partial_floor_still_loses():
    # the floor candidate rule: the lowest surface holding floor_share of the largest peak's area
    b = MeshBuilder()
    _plane(b, (0, 0), (6, 2.0), 0.0, Material("floor", kind="floor"))  # 12 m^2
    b.add_box((0.5, 2.5, 0.70), (5.5, 5.4, 0.73), Material("table", kind="furniture"))  # 14.5 m^2
    for x, y in ((0.6, 2.6), (5.3, 2.6), (0.6, 5.2), (5.3, 5.2)):
        b.add_box((x, y, 0.0), (x + 0.1, y + 0.1, 0.70), Material("leg", kind="furniture"))
    _walled(b, 6, 0.0, 2.5)
    _, rep = repair_scene(_raw(b), "scan2.ply")
    assert rep.floor_z[0] == pytest.approx(0.0, abs=1e-6)


def test_two_storeys_become_two_levels_and_a_roof_does_not():
    b = MeshBuilder()
    for z in (0.0, 3.0):
        b.add_box((0, 0, z - 0.2), (10, 8, z), Material("floor", kind="floor"))
        _walled(b, 8, z, z + 2.8)
    b.add_box((0, 0, 5.8), (10, 8, 6.0), Material("roof"))  # a roof slab: nothing stands on it
    s, rep = repair_scene(_raw(b), "house2.glb")
    assert rep.floor_z == pytest.approx([0.0, 3.0], abs=1e-5)
    assert [lv.floor_z for lv in s.levels] == pytest.approx([0.0, 3.0], abs=1e-5)
    assert s.levels[0].z_max <= 3.0 + 1e-5 and s.levels[1].z_min >= 2.8 - 1e-5
    tops = s.face_normals()[:, 2] > 0.9
    zc = s.triangles()[:, :, 2].mean(axis=1)
    assert set(s.face_level[tops & (np.abs(zc - 3.0) < 1e-4)].tolist()) == {1}  # upper floor on level 1
    assert set(s.face_level[(s.face_normals()[:, 2] < -0.9) & (np.abs(zc - 2.8) < 1e-4)].tolist()) == {0}
    one, _ = repair_scene(_raw(b), "house2.glb", RepairConfig(split_levels=False))
    assert len(one.levels) == 1


def test_walls_standing_on_nothing_is_no_floor_and_the_cause_is_named():
    b = MeshBuilder()
    _walled(b, 6, 0.0, 2.5)  # wall tops are the only upward area; something stands below them
    with pytest.raises(SceneError, match="nothing stands on"):
        repair_scene(_raw(b), "walls.obj")


def test_a_model_kilometres_away_is_dropped_and_does_not_fool_the_scale_check():
    # the AWS bookstore: one book's broken transform puts 12 faces 343 km above the floor
    b = MeshBuilder()
    room = make_room(size=8.0)
    b.add_mesh(room.vertices, room.faces, Material("room"))
    b.add_box((1, 1, 343_580.0), (1.2, 1.3, 343_580.05), Material("book", kind="clutter"))
    s, rep = repair_scene(_raw(b), "bookstore.world")
    assert rep.scale_suggested == 1.0 and rep.outlier_faces == 12 and rep.floor_z[0] == pytest.approx(0.0)
    assert s.bounds[1][2] == pytest.approx(2.5) and s.levels[0].z_max == pytest.approx(2.5)
    assert any("far from the rest" in m for m in rep.messages)
    kept, rep = repair_scene(_raw(b), "bookstore.world", RepairConfig(outlier_margin=0.0))
    assert rep.outlier_faces == 0 and kept.bounds[1][2] > 343_000
    assert suggest_scale(_raw(b).vertices, faces=_raw(b).faces) == 1.0


def test_open_body_faces():
    from navol.scenes.repair import open_body_faces

    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    assert not open_body_faces(room.faces).any()  # boxes are closed
    b = MeshBuilder()
    b.add_box((0, 0, 0), (1, 1, 1), Material("box"))
    s = b.build()
    lid_off = s.faces[s.face_normals()[:, 2] < 0.5]  # a box without its top
    _plane(b, (2, 2), (3, 3), 0.0, Material("rug"))
    s2 = b.build()
    assert open_body_faces(lid_off).all()
    assert open_body_faces(s2.faces).tolist() == [False] * 12 + [True, True]
