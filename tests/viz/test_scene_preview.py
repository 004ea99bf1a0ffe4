"""Top-down scene preview: classification of faces and a non-trivial PNG."""

from __future__ import annotations

import numpy as np
from PIL import Image

from navol.scenes import Level, Material, MeshBuilder
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.viz.scene_preview import FLOOR, OVERHEAD, RAISED, STANDING, classify_faces, preview_array, render_preview
from tests.conftest import make_room


def _tiny_scene():
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (4, 4, 0), Material("floor", kind="floor"))
    wall = Material("wall", (220, 220, 220), kind="wall")
    b.add_box((0, 0, 0), (0.1, 4, 2.5), wall)  # wall
    b.add_box((2, 0, 2.0), (2.1, 1, 2.5), Material("lintel", kind="door"))  # overhead
    wood = Material("wood", (150, 110, 70), kind="furniture")
    b.add_box((1, 1, 0.7), (2, 2, 0.74), wood)  # table top
    for x, y in ((1, 1), (1.95, 1), (1, 1.95), (1.95, 1.95)):
        b.add_box((x, y, 0), (x + 0.05, y + 0.05, 0.7), wood)
    b.add_box((3, 3, 0), (3.5, 3.5, 1.8), wood)  # cabinet
    return b.build([Level("0", 0.0, -0.05, 2.5, (0, 0, 4, 4))], {"name": "tiny"})


def test_classify_faces():
    sc = _tiny_scene()
    idx, top, cls = classify_faces(sc)
    tri = sc.triangles()[idx]
    cen = tri.mean(axis=1)

    def cls_at(x, y, z):
        k = np.argmin(np.abs(cen[:, 0] - x) + np.abs(cen[:, 1] - y) + 5 * np.abs(cen[:, 2] - z))
        return cls[k]

    assert cls_at(3.0, 2.5, 0.0) == FLOOR
    assert cls_at(1.5, 1.5, 0.74) == RAISED
    assert cls_at(0.05, 2.0, 2.5) == STANDING
    assert cls_at(2.05, 0.5, 2.5) == OVERHEAD
    assert cls_at(3.25, 3.25, 1.8) == STANDING
    assert (top >= 0).all()


def test_render_preview_png(tmp_path):
    sc = generate_scene(ProceduralConfig(style="office", seed=1, clutter=0.5))
    path = render_preview(sc, tmp_path / "sub" / "plan.png", dpi=60)
    assert path.exists() and path.stat().st_size > 20_000
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    dark = (img.max(axis=2) < 70).mean()  # walls are drawn near black
    assert 0.01 < dark < 0.3


def test_preview_array_plain_scene():
    arr = preview_array(make_room(), dpi=50)
    assert arr.dtype == np.uint8 and arr.ndim == 3 and arr.shape[2] == 3
    assert arr.std() > 10


def test_a_ceiling_of_either_winding_is_not_drawn_over_the_floor():
    room = make_room(size=5.0, wall_h=2.8)
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    v = np.array([[0, 0, 2.8], [5, 0, 2.8], [5, 5, 2.8], [0, 5, 2.8]], float)
    for faces in (quad, quad[:, ::-1]):  # facing up (wrong winding) and down
        b = MeshBuilder()
        b.add_mesh(room.vertices, room.faces, Material("wall", kind="wall"))
        b.add_mesh(v, faces, Material("plaster"))  # not named "ceiling": found by geometry
        sc = b.build([Level("0", 0.0, -0.05, 2.8, (0, 0, 5, 5))])
        idx, top, cls = classify_faces(sc)
        ceiling = idx >= room.num_triangles
        assert (cls[ceiling] == OVERHEAD).all()
        assert (cls[~ceiling & (top > 2.7)] == STANDING).all()  # wall tops are still drawn
        assert (cls[~ceiling & (top < 0.01)] == FLOOR).any()
