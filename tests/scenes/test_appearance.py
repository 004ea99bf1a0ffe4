"""Appearance randomisation changes colours and patterns, never geometry."""

from __future__ import annotations

import numpy as np

from navol.scenes.appearance import FAMILIES, family_of, randomize_appearance, sample_material
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.scenes.scene import PATTERNS
from tests.conftest import make_room


def test_randomize_keeps_geometry_changes_content():
    sc = generate_scene(ProceduralConfig(style="home", seed=2, clutter=0.5))
    out = randomize_appearance(sc, 7)
    assert out.geometry_hash() == sc.geometry_hash()
    assert out.content_hash() != sc.content_hash()
    np.testing.assert_array_equal(out.vertices, sc.vertices)
    np.testing.assert_array_equal(out.face_material, sc.face_material)
    assert [m.name for m in out.materials] == [m.name for m in sc.materials]
    assert [m.kind for m in out.materials] == [m.kind for m in sc.materials]
    assert all(m.pattern in PATTERNS for m in out.materials)
    changed = np.any(out.face_colors != sc.face_colors, axis=1).mean()
    assert changed > 0.9
    # per-object variation survives: faces of one material still carry several colours
    wood = [i for i, m in enumerate(out.materials) if m.name == "wood"][0]
    assert len(np.unique(out.face_colors[out.face_material == wood], axis=0)) > 3
    assert out.metadata["appearance"] == {"randomized": 1, "seed": 7}
    assert sc.metadata.get("appearance") is None  # input untouched


def test_randomize_is_seeded_and_varies_patterns():
    sc = make_room()
    a, b = randomize_appearance(sc, 1), randomize_appearance(sc, 1)
    assert a.content_hash() == b.content_hash()
    looks = {randomize_appearance(sc, np.random.default_rng(s)).content_hash() for s in range(6)}
    assert len(looks) == 6
    patterns = {randomize_appearance(sc, s).materials[0].pattern for s in range(20)}
    assert len(patterns) >= 2  # the floor's pattern is re-drawn too


def test_families_and_sampling():
    rng = np.random.default_rng(0)
    for fam, (kind, colors, patterns, _, _) in FAMILIES.items():
        m = sample_material(fam, fam, rng)
        assert m.kind == kind and m.pattern in {p for p, _ in patterns}
        assert family_of(m) == fam
    wall = make_room().materials[1]
    assert family_of(wall) == "paint"
