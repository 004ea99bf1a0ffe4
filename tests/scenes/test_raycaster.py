import numpy as np

from navol.scenes.raycaster import RayCaster
from tests.conftest import make_room


def test_hits_wall_at_known_distance():
    s = make_room(size=6.0, t=0.1)
    rc = RayCaster.from_scene(s, num_threads=2)
    n = 20000  # above the threading threshold
    o = np.tile([[3.0, 3.0, 1.0]], (n, 1)).astype(np.float32)
    d = np.tile([[1.0, 0.0, 0.0]], (n, 1)).astype(np.float32)
    h = rc.cast(o, d)
    assert h.hit.all()
    np.testing.assert_allclose(h.t, 6.0 - 0.1 - 3.0, atol=1e-5)
    assert s.face_material[h.face[0]] == 1  # wall


def test_miss_and_tfar():
    s = make_room()
    rc = RayCaster.from_scene(s, num_threads=1)
    o = np.array([[3.0, 3.0, 1.0], [3.0, 3.0, 10.0]], np.float32)
    d = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], np.float32)
    h = rc.cast(o, d, tfar=np.array([1.0, 100.0]))
    assert not h.hit.any() and np.isinf(h.t).all() and (h.face == -1).all()
    down = rc.cast(np.array([[3.0, 3.0, 1.0]]), np.array([[0.0, 0.0, -1.0]]), normals=True)
    assert down.t[0] == np.float32(1.0) and down.normal[0, 2] > 0
