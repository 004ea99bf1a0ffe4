"""3D-FRONT house JSON import: embedded architecture, furniture from 3D-FUTURE or boxes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from navol.errors import SceneError
from navol.scenes.front3d import Front3DConfig, load_front3d, quaternion_matrix
from navol.scenes.loader import load_scene_any
from navol.scenes.repair import repair_scene

S45 = math.sin(math.pi / 4)


def _flat(rows):
    return [float(x) for r in rows for x in r]


def _mesh(uid, mtype, pts, faces, material):
    n = len(pts)
    return {"uid": uid, "jid": "", "type": mtype, "xyz": _flat(pts), "normal": [0.0] * (3 * n),
            "uv": [0.0] * (2 * n), "faces": [int(i) for f in faces for i in f], "material": material}


def house_dict() -> dict:
    """A 5 m x 4 m room (house frame y-up): floor, one wall, a ceiling, a table, a chair, an invalid item."""
    floor = _mesh("mesh-floor", "Floor", [(0, 0, 0), (5, 0, 0), (5, 0, 4), (0, 0, 4)], [(0, 2, 1), (0, 3, 2)],
                  "mat-floor")
    wall = _mesh("mesh-wall", "WallInner", [(0, 0, 0), (5, 0, 0), (5, 2.8, 0), (0, 2.8, 0)],
                 [(0, 1, 2), (0, 2, 3)], "mat-wall")
    ceil = _mesh("mesh-ceil", "Ceiling", [(0, 2.8, 0), (5, 2.8, 0), (5, 2.8, 4), (0, 2.8, 4)],
                 [(0, 1, 2), (0, 2, 3)], "mat-ceil")
    ident = {"rot": [0, 0, 0, 1], "scale": [1, 1, 1], "pos": [0, 0, 0]}
    return {
        "uid": "house-0001", "jobid": "job", "version": "2.0",
        "material": [
            {"uid": "mat-floor", "jid": "jf", "texture": "", "normaltexture": "", "color": [180, 140, 100, 255]},
            {"uid": "mat-wall", "jid": "jw", "texture": "", "normaltexture": "", "color": [240, 240, 230, 255]},
            {"uid": "mat-ceil", "jid": "jc", "texture": "", "normaltexture": "", "color": [250, 250, 250, 255]},
        ],
        "furniture": [
            {"uid": "f-table", "jid": "jid-table", "title": "table/dining", "category": "Dining Table",
             "bbox": [1.2, 0.75, 0.8], "valid": True},
            {"uid": "f-chair", "jid": "jid-chair", "title": "chair", "valid": True},
            {"uid": "f-gone", "jid": "jid-gone", "title": "lamp", "valid": False, "bbox": [1, 1, 1]},
        ],
        "mesh": [floor, wall, ceil],
        "scene": {"uid": "scene-0001", "jid": "", "pos": [0, 0, 0], "rot": [0, 0, 0, 1], "scale": [1, 1, 1],
                  "room": [{
                      "type": "LivingRoom", "instanceid": "LivingRoom-17", "size": 20.0, **ident,
                      "children": [
                          {"ref": "f-table", "instanceid": "furniture/0", "pos": [2, 0, 2],
                           "rot": [0, S45, 0, S45], "scale": [1, 1, 1]},
                          {"ref": "f-chair", "instanceid": "furniture/1", "pos": [4, 0, 1], **{
                              k: v for k, v in ident.items() if k != "pos"}},
                          {"ref": "f-gone", "instanceid": "furniture/2", **ident},
                          {"ref": "mesh-floor", "instanceid": "mesh/0", **ident},
                          {"ref": "mesh-wall", "instanceid": "mesh/1", **ident},
                          {"ref": "mesh-ceil", "instanceid": "mesh/2", **ident},
                      ]}]},
    }


def _write(tmp_path, data, name="house.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


def _mat_faces(s, name):
    names = [m.name for m in s.materials]
    return s.face_material == names.index(name)


def _bounds(s, sel):
    pts = s.vertices[np.unique(s.faces[sel])]
    return np.stack([pts.min(0), pts.max(0)])


def test_quaternion_convention_is_xyzw():
    r = quaternion_matrix([0, S45, 0, S45])  # +90 deg about y
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(quaternion_matrix([0, 0, 0, 2]), np.eye(3))


def test_architecture_and_box_furniture(tmp_path):
    s = load_front3d(_write(tmp_path, house_dict()))
    assert s.metadata["furniture"] == {"models": 0, "boxes": 2, "skipped": 0}
    assert s.metadata["rooms"] == [{"type": "LivingRoom", "instanceid": "LivingRoom-17"}]
    floor = _mat_faces(s, "Floor")
    assert np.allclose(s.face_normals()[floor], [0, 0, 1])  # y-up floor ends facing +z
    assert (s.face_colors[floor] == (180, 140, 100)).all()
    np.testing.assert_allclose(_bounds(s, floor), [[0, -4, 0], [5, 0, 0]], atol=1e-6)
    assert {m.name: m.kind for m in s.materials}["WallInner"] == "wall"
    assert np.allclose(s.face_normals()[_mat_faces(s, "Ceiling")], [0, 0, -1])
    # the table box (1.2 x 0.75 x 0.8), turned 90 deg about the up axis, at house (2, 0, 2)
    np.testing.assert_allclose(_bounds(s, _mat_faces(s, "Dining Table")),
                               [[1.6, -2.6, 0.0], [2.4, -1.4, 0.75]], atol=1e-6)
    # the chair has no size information: the default box, standing on the floor
    np.testing.assert_allclose(_bounds(s, _mat_faces(s, "chair")), [[3.7, -1.3, 0.0], [4.3, -0.7, 0.8]],
                               atol=1e-6)
    assert "lamp" not in [m.name for m in s.materials]  # invalid furniture is not placed


def test_no_ceiling_option_and_repair(tmp_path):
    p = _write(tmp_path, house_dict())
    s = load_scene_any(p, include_ceiling=False)
    assert "Ceiling" not in [m.name for m in s.materials]
    r, rep = repair_scene(s, str(p))
    assert rep.floor_z[0] == pytest.approx(0.0) and r.levels[0].floor_z == 0.0


def _future_folder(root):
    """A 3D-FUTURE-style folder with one model: a 1.0 x 0.7 x 0.5 m box (y-up) with an mtl colour."""
    d = root / "jid-table"
    d.mkdir(parents=True)
    v = [(x, y, z) for x in (-0.5, 0.5) for y in (0.0, 0.7) for z in (-0.25, 0.25)]
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    lines = ["mtllib model.mtl", "o table"] + [f"v {a} {b} {c}" for a, b, c in v] + ["usemtl wood"]
    lines += [f"f {a} {b} {c} {e}" for a, b, c, e in quads]
    (d / "raw_model.obj").write_text("\n".join(lines) + "\n")
    (d / "model.mtl").write_text("newmtl wood\nKd 0.2 0.4 0.6\n")
    return root


def test_furniture_from_future_models(tmp_path):
    root = _future_folder(tmp_path / "3D-FUTURE-model")
    p = _write(tmp_path, house_dict())
    s = load_scene_any(p, future_dir=str(root))
    assert s.metadata["furniture"] == {"models": 1, "boxes": 1, "skipped": 0}  # the chair model is missing
    table = np.array(["Dining Table/" in m.name for m in s.materials])[s.face_material]
    assert table.sum() == 12  # six quads of the model, triangulated
    np.testing.assert_allclose(_bounds(s, table), [[1.75, -2.5, 0.0], [2.25, -1.5, 0.7]], atol=1e-6)
    assert (s.face_colors[table] == (51, 102, 153)).all()
    skip = load_front3d(p, Front3DConfig(future_dir=str(root), missing_model="skip"))
    assert skip.metadata["furniture"] == {"models": 1, "boxes": 0, "skipped": 1}
    with pytest.raises(SceneError, match="jid-chair"):
        load_front3d(p, Front3DConfig(future_dir=str(root), missing_model="raise"))
    with pytest.raises(SceneError, match="does not exist") as ei:
        load_front3d(p, Front3DConfig(future_dir=str(tmp_path / "nowhere")))
    assert "nowhere" in str(ei.value)


def test_bad_3dfront_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SceneError, match="not valid JSON") as ei:
        load_scene_any(bad)
    assert str(bad) in str(ei.value)
    with pytest.raises(SceneError, match="missing key 'scene'"):
        load_scene_any(_write(tmp_path, {"mesh": []}, "noscene.json"))
    data = house_dict()
    data["mesh"][0]["faces"] = [0, 1, 9]
    with pytest.raises(SceneError, match="mesh-floor.*out of range"):
        load_scene_any(_write(tmp_path, data, "badface.json"))
    data = house_dict()
    data["mesh"][1]["xyz"] = [0.0, 1.0]
    with pytest.raises(SceneError, match="mesh-wall"):
        load_scene_any(_write(tmp_path, data, "badxyz.json"))
    data = house_dict()
    data["mesh"][0]["xyz"][4] = float("nan")
    with pytest.raises(SceneError, match="NaN"):
        load_scene_any(_write(tmp_path, data, "nan.json"))
    empty = {"mesh": [], "furniture": [], "scene": {"room": []}}
    with pytest.raises(SceneError, match="no architecture"):
        load_scene_any(_write(tmp_path, empty, "empty.json"))
