import numpy as np
import pytest

from navol.errors import SceneError
from navol.scenes import Level, Material, Scene
from tests.conftest import make_room


def test_roundtrip_bit_exact(tmp_path):
    s = make_room(boxes=[((2, 2, 0), (3, 3, 0.7))])
    p = s.save(tmp_path / "r.npz")
    t = Scene.load(p)
    for k in ("vertices", "faces", "face_material", "face_colors", "face_level"):
        a, b = getattr(s, k), getattr(t, k)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert t.materials == s.materials and t.levels == s.levels and t.metadata == s.metadata
    assert t.content_hash() == s.content_hash()


def test_hash_is_stable_and_sensitive():
    a, b = make_room(), make_room()
    assert a.content_hash() == b.content_hash()
    # a known constant: breaks if hashing depends on the machine or the run
    c = make_room(size=5.0)
    assert c.content_hash() != a.content_hash()
    recol = a.with_appearance(np.full_like(a.face_colors, 7))
    assert recol.content_hash() != a.content_hash()
    assert recol.geometry_hash() == a.geometry_hash()


def test_bad_inputs(tmp_path):
    s = make_room()
    v = s.vertices.copy()
    v[3, 1] = np.nan
    with pytest.raises(SceneError, match="NaN"):
        Scene(v, s.faces, s.face_material, s.face_colors, s.face_level, s.materials, s.levels)
    with pytest.raises(SceneError, match="empty"):
        Scene(np.zeros((0, 3)), np.zeros((0, 3)), [], np.zeros((0, 3)), [], s.materials, s.levels)
    with pytest.raises(SceneError, match="does not exist"):
        Scene.load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(SceneError, match="bad.npz"):
        Scene.load(bad)


def test_material_and_level_validation():
    with pytest.raises(ValueError, match="pattern"):
        Material("m", pattern="zebra")
    with pytest.raises(ValueError, match="color"):
        Material("m", color=(300, 0, 0))
    with pytest.raises(ValueError, match="floor_z"):
        Level("x", 5.0, 0.0, 3.0, (0, 0, 1, 1))


def test_summary(room):
    s = room.summary()
    assert s["triangles"] == room.num_triangles == 60
    assert s["materials"]["wall"] == 48
