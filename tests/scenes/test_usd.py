"""USD import through usd-core: stage up axis, metersPerUnit, transforms, colours, polygons."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

from navol.errors import SceneError
from navol.scenes import usd as usd_mod
from navol.scenes.loader import load_scene_any
from navol.scenes.repair import repair_scene
from navol.scenes.usd import fan_triangulate, load_usd


def _quad_y_up(stage, path, size_cm, y, color=None, flip=False):
    """A horizontal square (y-up stage) of side ``size_cm`` at height ``y``, normal +y (or -y)."""
    m = UsdGeom.Mesh.Define(stage, path)
    s = size_cm
    m.CreatePointsAttr([(0, y, 0), (0, y, -s), (s, y, -s), (s, y, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3] if flip else [0, 3, 2, 1])
    if color is not None:
        m.CreateDisplayColorAttr([color])
    return m


def _write_stage(path):
    """A y-up, centimetre stage: a 6 m floor under an Xform moved +1 m in x, a coloured box wall."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    world = UsdGeom.Xform.Define(stage, "/World")
    world.AddTranslateOp().Set(Gf.Vec3d(100, 0, 0))
    _quad_y_up(stage, "/World/Floor", 600, 0.0, color=(0.5, 0.25, 1.0))
    # a pentagon ceiling: counter-clockwise seen from above, but leftHanded, so it faces down
    ceil = UsdGeom.Mesh.Define(stage, "/World/Ceiling")
    ceil.CreatePointsAttr([(0, 250, 0), (300, 250, 0), (600, 250, -300), (300, 250, -600), (0, 250, -600)])
    ceil.CreateFaceVertexCountsAttr([5])
    ceil.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 4])
    ceil.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    # a wall with per-face (uniform) colours and a bound preview-surface material
    wall = UsdGeom.Mesh.Define(stage, "/World/Wall")
    wall.CreatePointsAttr([(0, 0, 0), (600, 0, 0), (600, 250, 0), (0, 250, 0)])
    wall.CreateFaceVertexCountsAttr([3, 3])
    wall.CreateFaceVertexIndicesAttr([0, 1, 2, 0, 2, 3])
    pv = wall.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
    pv.Set([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
    mat = UsdShade.Material.Define(stage, "/World/Looks/PaintedWall")
    shader = UsdShade.Shader.Define(stage, "/World/Looks/PaintedWall/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.8, 0.8, 0.6))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(wall.GetPrim()).Bind(mat)
    hidden = _quad_y_up(stage, "/World/Hidden", 50, 100.0)
    hidden.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    stage.GetRootLayer().Save()
    return path


def test_stage_axes_units_transforms_and_colours(tmp_path):
    s = load_usd(_write_stage(tmp_path / "room.usda"))
    assert s.metadata["up"] == "y" and s.metadata["meters_per_unit"] == pytest.approx(0.01)
    np.testing.assert_allclose(s.bounds, [[1, 0, 0], [7, 6, 2.5]], atol=1e-5)
    n = s.face_normals()
    z = s.triangles()[:, :, 2].mean(1)
    floor = np.abs(z) < 1e-6
    assert floor.sum() == 2 and np.allclose(n[floor], [0, 0, 1], atol=1e-6)
    assert (s.face_colors[floor] == (128, 64, 255)).all()
    ceil = np.abs(z - 2.5) < 1e-6
    assert ceil.sum() == 3 and np.allclose(n[ceil], [0, 0, -1], atol=1e-6)  # pentagon -> 3 triangles
    names = [m.name for m in s.materials]
    wall = s.face_material == names.index("PaintedWall")
    assert wall.sum() == 2 and s.materials[names.index("PaintedWall")].color == (204, 204, 153)
    assert sorted(map(tuple, s.face_colors[wall])) == [(0, 255, 0), (255, 0, 0)]
    assert s.num_triangles == 7  # the invisible prim is skipped


def test_z_up_stage_in_metres_and_repair(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "z.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    m = UsdGeom.Mesh.Define(stage, "/Floor")
    m.CreatePointsAttr([(0, 0, 0.3), (5, 0, 0.3), (5, 5, 0.3), (0, 5, 0.3)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    stage.GetRootLayer().Save()
    s = load_scene_any(tmp_path / "z.usda")
    assert np.allclose(s.face_normals(), [0, 0, 1])
    r, rep = repair_scene(s, "z.usda")
    assert rep.floor_z[0] == pytest.approx(0.3) and r.bounds[1][2] == pytest.approx(0.0)


def test_fan_triangulate():
    tris, poly = fan_triangulate(np.array([3, 5, 4]), np.arange(12))
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7], [8, 9, 10], [8, 10, 11]]
    assert poly.tolist() == [0, 1, 1, 1, 2, 2]
    with pytest.raises(ValueError):
        fan_triangulate(np.array([3, 3]), np.arange(5))


def test_bad_usd_files(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Xform \"A\" {{{ broken\n")
    with pytest.raises(SceneError, match="cannot be opened as USD") as ei:
        load_scene_any(bad)
    assert str(bad) in str(ei.value)
    empty_stage = tmp_path / "nomesh.usda"
    st = Usd.Stage.CreateNew(str(empty_stage))
    UsdGeom.Xform.Define(st, "/World")
    st.GetRootLayer().Save()
    with pytest.raises(SceneError, match="no triangle meshes"):
        load_scene_any(empty_stage)


def test_missing_usd_core_is_a_clear_error(tmp_path, monkeypatch):
    p = _write_stage(tmp_path / "room.usda")
    monkeypatch.setattr(usd_mod, "_pxr", lambda: None)
    with pytest.raises(SceneError, match=r"usd-core.*navol\[usd\]"):
        load_scene_any(p)


def test_instances_and_time_sampled_points(tmp_path):
    p = tmp_path / "inst.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    proto = UsdGeom.Xform.Define(stage, "/Protos/Tile")
    stage.GetPrimAtPath("/Protos").SetSpecifier(Sdf.SpecifierClass)
    m = UsdGeom.Mesh.Define(stage, "/Protos/Tile/Quad")
    m.GetPointsAttr().Set([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], Usd.TimeCode(1.0))  # time samples only
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    for i in range(3):
        x = UsdGeom.Xform.Define(stage, f"/World/T{i}")
        x.AddTranslateOp().Set(Gf.Vec3d(2.0 * i, 0, 0))
        x.GetPrim().GetReferences().AddInternalReference(proto.GetPath())
        x.GetPrim().SetInstanceable(True)
    stage.GetRootLayer().Save()
    s = load_scene_any(p)
    assert s.num_triangles == 6
    np.testing.assert_allclose(s.bounds, [[0, 0, 0], [5, 1, 0]], atol=1e-6)


def test_unauthored_meters_per_unit_is_centimetres(tmp_path):
    p = tmp_path / "plain.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    m = UsdGeom.Mesh.Define(stage, "/Quad")
    m.CreatePointsAttr([(0, 0, 0), (500, 0, 0), (500, 500, 0), (0, 500, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    stage.GetRootLayer().Save()
    s = load_scene_any(p)  # USD's fallback unit is the centimetre
    assert s.metadata["meters_per_unit"] == pytest.approx(0.01)
    np.testing.assert_allclose(s.bounds[1], [5, 5, 0], atol=1e-6)
