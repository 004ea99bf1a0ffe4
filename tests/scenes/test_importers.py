"""GLB/GLTF/OBJ/PLY import (trimesh), the dispatcher and bad-input errors."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from navol.errors import ConfigError, SceneError
from navol.scenes import Scene
from navol.scenes.importers import ImportConfig, guess_kind, load_mesh_file
from navol.scenes.loader import load_scene_any
from navol.scenes.repair import repair_scene
from tests.conftest import FLOOR, make_room

Z_TO_Y = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # z-up (x, y, z) -> y-up (x, z, -y)


def _export(scene: Scene, path, y_up: bool = True):
    """Write ``scene`` with per-face colours (vertices unmerged so colours stay per face)."""
    v = scene.vertices.astype(np.float64)
    if y_up:
        v = v @ Z_TO_Y.T
    m = trimesh.Trimesh(v, scene.faces, process=False)
    m.unmerge_vertices()
    m.visual.face_colors = np.concatenate([scene.face_colors, np.full((scene.num_triangles, 1), 255, np.uint8)], 1)
    m.export(str(path))
    return path


def _signature(s: Scene) -> np.ndarray:
    """Per-face (centroid, normal, colour), rounded and sorted: comparable across vertex order."""
    t = s.triangles().astype(np.float64)
    sig = np.concatenate([t.mean(1), s.face_normals(), s.face_colors.astype(np.float64)], 1).round(4)
    return sig[np.lexsort(sig.T[::-1])]


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_y_up_formats_become_z_up_with_colours(tmp_path, suffix):
    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.7))])
    s = load_mesh_file(_export(room, tmp_path / f"r{suffix}"))
    assert s.metadata["up"] == "y"
    np.testing.assert_allclose(s.bounds, room.bounds, atol=1e-5)
    np.testing.assert_allclose(_signature(s), _signature(room), atol=1e-3)
    # the floor's top is a +z face at z = 0 carrying the floor colour
    n, c = s.face_normals(), s.triangles()[:, :, 2].mean(1)
    top = (n[:, 2] > 0.99) & (np.abs(c) < 1e-6) & (s.face_colors == FLOOR.color).all(1)
    assert top.sum() == 2


def test_ply_defaults_to_z_up_and_up_override(tmp_path):
    room = make_room()
    s = load_mesh_file(_export(room, tmp_path / "r.ply", y_up=False))
    assert s.metadata["up"] == "z"
    np.testing.assert_allclose(_signature(s), _signature(room), atol=1e-3)
    # the same y-up OBJ read as if it were z-up keeps its y-up extent
    obj = _export(room, tmp_path / "r.obj")
    raw = load_mesh_file(obj, up="z")
    np.testing.assert_allclose(raw.bounds[1], [6.0, 2.5, 0.0], atol=1e-5)
    yup = load_scene_any(tmp_path / "r.ply", up="y")
    np.testing.assert_allclose(yup.bounds[1], [6.0, 0.05, 6.0], atol=1e-5)


def test_scale_option(tmp_path):
    s = load_mesh_file(_export(make_room(), tmp_path / "r.glb"), scale=0.5)
    np.testing.assert_allclose(s.bounds[1], [3.0, 3.0, 1.25], atol=1e-5)


def _two_material_glb(path):
    floor = trimesh.creation.box((4, 4, 0.1))
    floor.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        name="oak_floor", baseColorFactor=[200, 100, 50, 255]))
    wall = trimesh.creation.box((4, 0.1, 2.5))
    wall.apply_translation([0, 2, 1.25])
    wall.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        name="plaster_wall", baseColorFactor=[20, 220, 90, 255]))
    sc = trimesh.Scene()
    sc.add_geometry(floor, geom_name="floor")
    sc.add_geometry(wall, geom_name="wall", transform=trimesh.transformations.translation_matrix([1, 0, 0]))
    sc.export(str(path))
    return path


def test_one_material_per_source_material_and_node_transforms(tmp_path):
    s = load_mesh_file(_two_material_glb(tmp_path / "m.glb"), up="z")
    names = {m.name: m for m in s.materials}
    assert set(names) == {"oak_floor", "plaster_wall"}
    assert names["oak_floor"].color == (200, 100, 50) and names["oak_floor"].kind == "floor"
    assert names["plaster_wall"].kind == "wall"
    wall = s.face_material == [m.name for m in s.materials].index("plaster_wall")
    assert (s.face_colors[wall] == (20, 220, 90)).all()
    # the node's translation (+1 m in x) was applied
    np.testing.assert_allclose(s.vertices[np.unique(s.faces[wall])][:, 0].min(), -1.0, atol=1e-5)


def test_texture_colours_are_sampled(tmp_path):
    from PIL import Image

    img = Image.new("RGB", (4, 4), (10, 200, 30))
    m = trimesh.creation.box((2, 2, 2))
    m.unmerge_vertices()
    uv = np.full((len(m.vertices), 2), 0.5)
    m.visual = trimesh.visual.TextureVisuals(uv=uv, material=trimesh.visual.material.PBRMaterial(
        name="tex", baseColorTexture=img, baseColorFactor=[255, 255, 255, 255]))
    p = tmp_path / "t.glb"
    m.export(str(p))
    s = load_mesh_file(p)
    assert np.abs(s.face_colors.astype(int) - [10, 200, 30]).max() <= 2
    flat = load_mesh_file(p, cfg=ImportConfig(texture_colors=False))
    assert (flat.face_colors == 255).all()  # base colour factor only


def test_npz_dispatch_roundtrip(tmp_path):
    room = make_room()
    p = room.save(tmp_path / "r.npz")
    assert load_scene_any(p).content_hash() == room.content_hash()


def test_import_then_repair_puts_floor_at_zero(tmp_path):
    room = make_room()
    raised = Scene(room.vertices + np.float32([0, 0, 0.7]), room.faces, room.face_material, room.face_colors,
                   room.face_level, room.materials, room.levels)
    s, rep = repair_scene(load_mesh_file(_export(raised, tmp_path / "r.glb")), "r.glb")
    assert rep.floor_z[0] == pytest.approx(0.7, abs=1e-5)
    assert s.levels[0].floor_z == 0.0 and s.bounds[0][2] == pytest.approx(-0.05, abs=1e-5)


def test_guess_kind_and_config_validation():
    assert guess_kind("WallInner") == "wall" and guess_kind("Floor") == "floor"
    assert guess_kind("CustomizedCeiling") == "ceiling" and guess_kind("xyz") == "other"
    with pytest.raises(ConfigError, match="ImportConfig.up"):
        ImportConfig(up="x")
    with pytest.raises(ConfigError, match="ImportConfig.scale"):
        ImportConfig(scale=-1.0)


# ------------------------------------------------------------------ bad input
def _raises(path, match, **kw):
    with pytest.raises(SceneError, match=match) as ei:
        load_scene_any(path, **kw)
    e = ei.value
    assert e.source == str(path) and str(path) in str(e)
    assert e.__cause__ is None  # no reader traceback chained into ours
    return e


def test_missing_file(tmp_path):
    _raises(tmp_path / "nope.glb", "does not exist")


def test_empty_file(tmp_path):
    for suffix in (".glb", ".obj", ".ply", ".npz", ".usda", ".json"):
        p = tmp_path / f"empty{suffix}"
        p.write_bytes(b"")
        _raises(p, "empty")


def test_nan_vertices(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    _raises(p, "NaN")


def test_wrong_format_content(tmp_path):
    p = tmp_path / "junk.glb"
    p.write_bytes(b"this is not a mesh at all\n" * 10)
    _raises(p, "does not match its extension")
    q = tmp_path / "junk.obj"
    q.write_text("hello world\nnothing here\n")
    _raises(q, "does not match")


def test_wrong_extension(tmp_path):
    room = make_room()
    obj = _export(room, tmp_path / "r.obj")
    wrong = tmp_path / "r.ply"
    wrong.write_bytes(obj.read_bytes())
    e = _raises(wrong, "looks like OBJ")
    assert ".ply" in e.problem


def test_unknown_extension_and_directory(tmp_path):
    p = tmp_path / "scene.xyz"
    p.write_text("1 2 3\n")
    _raises(p, "unknown scene format")
    _raises(tmp_path, "directory")


def test_truncated_glb(tmp_path):
    room = make_room()
    good = _export(room, tmp_path / "g.glb").read_bytes()
    p = tmp_path / "cut.glb"
    p.write_bytes(good[: len(good) // 2])
    _raises(p, "cannot be read as GLB")


def test_corrupt_npz(tmp_path):
    p = tmp_path / "bad.npz"
    buf = io.BytesIO()
    np.savez(buf, a=np.zeros(3))
    p.write_bytes(buf.getvalue())
    _raises(p, "not a NavOL scene file")


def test_no_floor_after_import(tmp_path):
    walls = trimesh.creation.box((4, 0.1, 2.5))  # a single wall slab: no upward area of 0.5 m^2
    p = tmp_path / "wall.ply"
    walls.export(str(p))
    s = load_scene_any(p)
    with pytest.raises(SceneError, match="no floor") as ei:
        repair_scene(s, str(p))
    assert str(p) in str(ei.value)


def test_unreadable_file(tmp_path, monkeypatch):
    from navol.scenes import importers

    p = _export(make_room(), tmp_path / "r.glb")

    def deny(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(importers, "open", deny, raising=False)
    _raises(p, "cannot be read.*Permission denied")


def test_same_name_different_materials_stay_apart(tmp_path):
    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.box((1, 1, 1))
    b.apply_translation([3, 0, 0])
    for m, rgb in ((a, [255, 0, 0, 255]), (b, [0, 0, 255, 255])):
        m.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
            name="paint", baseColorFactor=rgb))
    sc = trimesh.Scene()
    sc.add_geometry(a, geom_name="a")
    sc.add_geometry(b, geom_name="b")
    p = tmp_path / "two.glb"
    sc.export(str(p))
    s = load_mesh_file(p)
    assert sorted(m.name for m in s.materials) == ["paint", "paint#2"]
    assert sorted(m.color for m in s.materials) == [(0, 0, 255), (255, 0, 0)]
    for i, m in enumerate(s.materials):
        assert (s.face_colors[s.face_material == i] == m.color).all()


def test_gltf_with_external_buffer(tmp_path):
    room = make_room()
    v = room.vertices.astype(np.float64) @ Z_TO_Y.T
    files = trimesh.Trimesh(v, room.faces, process=False).export(file_type="gltf")
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    s = load_scene_any(tmp_path / "model.gltf")
    assert s.metadata["up"] == "y"
    np.testing.assert_allclose(s.bounds, room.bounds, atol=1e-5)
