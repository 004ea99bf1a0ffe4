"""Procedural generator: determinism, plan sizes, doors, tables, connectivity, knobs, config errors."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import ndimage

from navol.config import from_dict
from navol.errors import ConfigError
from navol.errors import SceneError
from navol.scenes.procedural import GENERATOR_VERSION, STYLES, ProceduralConfig, generate_from_spec, generate_scene
from navol.scenes.raycaster import RayCaster
from navol.scenes.scene import PATTERNS

# Content hashes of seed 0 per style. A generator change that alters the output must bump
# GENERATOR_VERSION and update these (that is the point of the test).
HASHES = {
    "home": "cd40eb6937ccae9091c1d805481d8f6ad0202aa51408bb240f3964fec01054f7",
    "office": "19fe7b6d46fea5b71008383159c95c284aa944c4a3b1278e7c5e5ccdd14f8269",
    "cluttered": "1451b330d2f25b0c5827d08dfb6e7a67eb403f021fe4699892caedd01c51e2f2",
}
SEEDS = (0, 1, 2)


@functools.lru_cache(maxsize=None)
def scene(style: str, seed: int, **kw):
    return generate_scene(ProceduralConfig(style=style, seed=seed, **kw))


def occupancy(sc, res: float = 0.05, height: float = 1.0):
    """(nx, ny) bool grid of level 0 blocked for a robot of ``height`` [m], grid origin (x0, y0).

    A cell is blocked when an upward ray from 2 cm above the floor at its centre starts inside a
    solid (leaves through a back face) or meets geometry below ``height``.
    """
    x0, y0, x1, y1 = sc.levels[0].bounds
    xs, ys = np.arange(x0 + res / 2, x1, res), np.arange(y0 + res / 2, y1, res)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    o = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.02)], 1).astype(np.float32)
    d = np.tile(np.array([[0, 0, 1]], np.float32), (len(o), 1))
    hits = RayCaster.from_scene(sc, 1).cast(o, d, normals=True)
    blocked = (hits.hit & (hits.normal[:, 2] > 0)) | (hits.t < height - 0.02)
    return blocked.reshape(gx.shape), (x0, y0)


def test_same_config_same_hash_and_pinned_hashes():
    assert GENERATOR_VERSION == 4
    for style in STYLES:
        a = scene(style, 0)
        b = generate_scene(ProceduralConfig(style=style, seed=0))
        assert a.content_hash() == b.content_hash() == HASHES[style], style
    assert scene("home", 1).content_hash() != scene("home", 0).content_hash()


def test_metadata_regenerates_the_scene():
    sc = scene("office", 1)
    md = sc.metadata
    assert md["generator"] == "navol.procedural" and md["generator_version"] == GENERATOR_VERSION
    again = generate_scene(from_dict(ProceduralConfig, md["spec"]))
    assert again.content_hash() == sc.content_hash()
    assert {"rooms", "doors", "objects", "wall_height", "wall_thickness", "footprint"} <= set(md)
    assert generate_from_spec(md["spec"]).content_hash() == sc.content_hash()
    assert generate_from_spec(md).content_hash() == sc.content_hash()
    with pytest.raises(SceneError, match="generator version"):
        generate_from_spec({**md, "generator_version": GENERATOR_VERSION + 1})
    with pytest.raises(ConfigError, match="unknown fields"):
        generate_from_spec({**md["spec"], "colour": 3})


@pytest.mark.parametrize("style", STYLES)
def test_plan_size_rooms_floor_and_materials(style):
    for seed in SEEDS:
        sc = scene(style, seed)
        md = sc.metadata
        fx0, fy0, fx1, fy1 = md["footprint"]
        assert 8.0 <= max(fx1 - fx0, fy1 - fy0) <= 25.0 and min(fx1 - fx0, fy1 - fy0) >= 5.0
        assert 3 <= len(md["rooms"]) <= 10
        assert 2.5 <= md["wall_height"] <= 3.0 and 0.1 <= md["wall_thickness"] <= 0.2
        lv = sc.levels[0]
        assert lv.name == "0" and lv.floor_z == 0.0 and lv.z_min == pytest.approx(-0.05)
        kinds = np.array([m.kind for m in sc.materials])[sc.face_material]
        floor_z = sc.triangles()[kinds == "floor"][..., 2]
        assert floor_z.max() == 0.0 and floor_z.min() == pytest.approx(-0.05)
        assert {"floor", "wall", "furniture"} <= set(kinds)
        assert all(m.pattern in PATTERNS for m in sc.materials)
        assert sc.num_triangles < 50_000
        # rooms tile the footprint
        area = sum((r["rect"][2] - r["rect"][0]) * (r["rect"][3] - r["rect"][1]) for r in md["rooms"])
        assert area == pytest.approx((fx1 - fx0) * (fy1 - fy0), rel=1e-6)


def test_door_widths_narrow_ones_and_lintels():
    widths = []
    for style in ("home", "office"):
        for seed in SEEDS:
            sc = scene(style, seed)
            doors = [d for d in sc.metadata["doors"] if d["kind"] == "door"]
            w = [d["width"] for d in doors]
            widths += w
            assert min(w) <= 0.72, (style, seed, w)  # every home/office has a narrow door
            rc = RayCaster.from_scene(sc, 1)
            o = np.array([[*d["center"], 1.0] for d in doors], np.float32)
            up = rc.cast(o, np.tile(np.array([[0, 0, 1]], np.float32), (len(o), 1)))
            np.testing.assert_allclose(up.t + 1.0, [d["height"] for d in doors], atol=2e-3)  # lintel overhead
            assert all(2.0 <= d["height"] <= 2.1 for d in doors)
    assert min(widths) >= 0.6 and max(widths) <= 1.2
    assert any(w <= 0.72 for w in widths) and any(w >= 0.9 for w in widths)


def test_tables_have_legs_and_clear_space_under():
    hits = 0
    for style, seed in (("home", 0), ("home", 2), ("office", 0), ("cluttered", 1)):
        sc = scene(style, seed)
        tables = [o for o in sc.metadata["objects"] if o["type"] in ("dining_set", "meeting_set", "table")]
        if not tables:
            continue
        rc = RayCaster.from_scene(sc, 1)
        c = np.array([[(o["bbox"][0] + o["bbox"][3]) / 2, (o["bbox"][1] + o["bbox"][4]) / 2, 0.1] for o in tables])
        up = rc.cast(c.astype(np.float32), np.tile(np.array([[0, 0, 1]], np.float32), (len(c), 1)), normals=True)
        assert (up.normal[:, 2] < 0).all()  # the underside of the top, seen from below
        np.testing.assert_array_less(up.t + 0.1, 0.74)
        np.testing.assert_array_less(0.66, up.t + 0.1)
        # a low robot (0.5 m) can pass under the top, a tall one (1.0 m) cannot
        low, _ = occupancy(sc, height=0.5)
        tall, (x0, y0) = occupancy(sc, height=1.0)
        i, j = ((c[:, 0] - x0) / 0.05).astype(int), ((c[:, 1] - y0) / 0.05).astype(int)
        assert not low[i, j].any() and tall[i, j].all()
        hits += len(tables)
    assert hits >= 4


@pytest.mark.parametrize("style", STYLES)
def test_every_room_reachable_for_a_025m_robot(style):
    for seed in SEEDS:
        sc = scene(style, seed)
        blocked, (x0, y0) = occupancy(sc)
        free = ndimage.distance_transform_edt(~blocked) * 0.05 >= 0.25
        lab, _ = ndimage.label(free)
        counts = np.bincount(lab.ravel())
        counts[0] = 0
        main = counts.argmax()
        assert counts[main] >= 0.9 * free.sum(), (style, seed)
        for r in sc.metadata["rooms"]:
            a, b, c, d = r["interior"]
            sub = lab[int((a - x0) / 0.05):int((c - x0) / 0.05), int((b - y0) / 0.05):int((d - y0) / 0.05)]
            assert (sub == main).sum() * 0.0025 >= 1.0, (style, seed, r["name"])


def test_clutter_size_and_ceiling_knobs():
    bare = scene("home", 1, clutter=0.0)
    base, dense = scene("home", 1), scene("home", 1, clutter=2.0)
    assert bare.metadata["objects"] == []
    assert len(dense.metadata["objects"]) > len(base.metadata["objects"]) > 0
    assert bare.metadata["rooms"] == base.metadata["rooms"]  # clutter does not move walls
    big = scene("home", 1, size=1.5)
    f, g = base.metadata["footprint"], big.metadata["footprint"]
    assert (g[2] * g[3]) > 1.5 * (f[2] * f[3])
    ceil = scene("home", 1, ceiling=True)
    assert any(m.kind == "ceiling" for m in ceil.materials)
    r = ceil.metadata["rooms"][0]["interior"]
    up = RayCaster.from_scene(ceil, 1).cast(np.array([[(r[0] + r[2]) / 2 + 0.01, (r[1] + r[3]) / 2, 2.3]], np.float32),
                                            np.array([[0, 0, 1]], np.float32))
    assert up.hit[0] and up.t[0] + 2.3 <= ceil.metadata["wall_height"] + 1e-3
    assert ceil.levels[0].z_max == pytest.approx(ceil.metadata["wall_height"] + 0.05)


def test_large_seeds_work():
    sc = generate_scene(ProceduralConfig(style="cluttered", seed=2**40 + 7))
    assert 3 <= len(sc.metadata["rooms"]) <= 10


@pytest.mark.parametrize("kw, field", [
    ({"style": "castle"}, "style"), ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"size": 0.0}, "size"),
    ({"clutter": -0.5}, "clutter"), ({"max_rooms": 2}, "max_rooms"), ({"door_width": (0.4, 1.0)}, "door_width"),
    ({"door_width": (1.0, 0.8)}, "door_width"), ({"wall_height": (2.0, 2.2)}, "wall_height"),
    ({"door_height": (2.0, 2.6)}, "door_height"), ({"floor_thickness": 0.0}, "floor_thickness"),
])
def test_bad_config_raises_naming_the_field(kw, field):
    with pytest.raises(ConfigError, match=f"ProceduralConfig.{field}"):
        ProceduralConfig(**kw)


def test_door_graph_connected_with_dead_ends_and_loops_and_clear_door_zones():
    loops = 0
    for style in STYLES:
        dead_end = False
        for seed in SEEDS:
            md = scene(style, seed).metadata
            n = len(md["rooms"])
            parent = list(range(n))

            def find(i):
                while parent[i] != i:
                    i = parent[i]
                return i
            degree = [0] * n
            for d in md["doors"]:
                a, b = d["rooms"]
                parent[find(a)] = find(b)
                degree[a] += 1
                degree[b] += 1
            assert len({find(i) for i in range(n)}) == 1, (style, seed)
            dead_end |= 1 in degree
            loops += len(md["doors"]) > n - 1
            t = md["wall_thickness"]
            for d in md["doors"]:  # nothing stands within 0.8 m of a doorway, on either side
                (cx, cy), hw = d["center"], d["width"] / 2
                zone = ((cx - t / 2 - 0.8, cy - hw - 0.1, cx + t / 2 + 0.8, cy + hw + 0.1) if d["normal"] == "x"
                        else (cx - hw - 0.1, cy - t / 2 - 0.8, cx + hw + 0.1, cy + t / 2 + 0.8))
                for o in md["objects"]:
                    x0, y0, _, x1, y1, _ = o["bbox"]
                    assert not (x0 < zone[2] and zone[0] < x1 and y0 < zone[3] and zone[1] < y1), (style, seed, o)
        assert dead_end, style
    assert loops >= 1
