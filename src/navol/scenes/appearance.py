"""Appearance: material palettes and a re-texturing randomisation.

The paper re-textures its 3D-FRONT scenes with BlenderProc so the policy does
not overfit to one look. Here a scene's look is its materials (base colour,
procedural pattern from :data:`navol.scenes.scene.PATTERNS`, pattern colour and
scale) and its per-face colours. :func:`randomize_appearance` redraws every
material from a palette of its *family* (wood, tile, carpet, paint, fabric,
metal, ...), sometimes switching floor/wall families, and maps each face's
colour through the change so per-object variation survives. Geometry is never
touched: ``geometry_hash()`` is unchanged, ``content_hash()`` changes.
"""

from __future__ import annotations

import numpy as np

from navol.scenes.scene import Material, Scene

__all__ = ["FAMILIES", "sample_material", "family_of", "randomize_appearance"]

# family -> (material kind, base colours, [(pattern, weight)], pattern-colour factor range, scale range [m])
FAMILIES: dict[str, tuple[str, tuple, tuple, tuple[float, float], tuple[float, float]]] = {
    "wood": ("furniture", ((150, 111, 76), (181, 137, 94), (120, 84, 56), (196, 164, 122), (99, 70, 47),
                           (210, 180, 140), (140, 100, 70)),
             (("wood", 0.7), ("stripes", 0.2), ("solid", 0.1)), (0.7, 0.85), (0.15, 0.5)),
    "fabric": ("furniture", ((90, 100, 130), (140, 60, 60), (70, 110, 90), (180, 170, 150), (60, 60, 70),
                             (150, 120, 90), (110, 130, 160), (170, 140, 160), (200, 190, 170)),
               (("noise", 0.6), ("solid", 0.2), ("checker", 0.1), ("stripes", 0.1)), (0.75, 0.9), (0.05, 0.2)),
    "linen": ("furniture", ((235, 232, 225), (210, 220, 235), (230, 215, 200), (220, 230, 220), (200, 200, 210)),
              (("solid", 0.5), ("stripes", 0.3), ("noise", 0.2)), (0.85, 0.95), (0.1, 0.3)),
    "metal": ("furniture", ((120, 124, 130), (80, 82, 88), (170, 172, 176), (50, 52, 58), (200, 200, 205),
                            (90, 110, 130)),
              (("solid", 0.7), ("noise", 0.3)), (0.85, 0.95), (0.05, 0.2)),
    "plastic": ("clutter", ((200, 60, 50), (50, 120, 190), (60, 160, 80), (230, 190, 50), (90, 90, 95),
                            (240, 240, 240)),
                (("solid", 0.8), ("noise", 0.2)), (0.8, 0.9), (0.05, 0.2)),
    "cardboard": ("clutter", ((180, 140, 95), (165, 125, 85), (195, 160, 115), (150, 115, 80)),
                  (("noise", 0.6), ("solid", 0.3), ("stripes", 0.1)), (0.8, 0.9), (0.05, 0.3)),
    "ceramic": ("furniture", ((240, 240, 238), (225, 228, 230), (235, 230, 220), (215, 225, 230)),
                (("solid", 0.8), ("noise", 0.2)), (0.9, 0.97), (0.05, 0.2)),
    "plant": ("furniture", ((60, 120, 50), (80, 140, 60), (40, 100, 45), (100, 150, 70), (70, 110, 40)),
              (("noise", 0.9), ("solid", 0.1)), (0.6, 0.8), (0.03, 0.1)),
    "pot": ("furniture", ((170, 90, 60), (150, 150, 150), (60, 60, 60), (210, 200, 190), (120, 70, 50)),
            (("solid", 0.7), ("stripes", 0.3)), (0.75, 0.9), (0.05, 0.15)),
    "screen": ("furniture", ((25, 25, 30), (40, 40, 45), (30, 35, 45)), (("solid", 1.0),), (0.9, 1.0), (0.1, 0.2)),
    "concrete": ("wall", ((150, 150, 148), (170, 168, 160), (130, 132, 135), (185, 180, 172)),
                 (("noise", 0.8), ("solid", 0.2)), (0.85, 0.95), (0.1, 0.5)),
    "floor_wood": ("floor", ((150, 111, 76), (181, 137, 94), (120, 84, 56), (196, 164, 122), (165, 120, 80),
                             (205, 175, 135)),
                   (("wood", 0.75), ("stripes", 0.25)), (0.75, 0.88), (0.15, 0.4)),
    "floor_tile": ("floor", ((220, 220, 215), (200, 200, 195), (180, 185, 190), (230, 225, 210), (150, 160, 170),
                             (210, 195, 175), (120, 120, 125)),
                   (("grid", 0.5), ("checker", 0.4), ("solid", 0.1)), (0.6, 0.9), (0.3, 0.6)),
    "floor_carpet": ("floor", ((120, 110, 100), (90, 100, 120), (140, 130, 120), (100, 115, 100), (150, 140, 160),
                               (110, 90, 90), (70, 75, 85)),
                     (("noise", 0.7), ("solid", 0.15), ("grid", 0.15)), (0.8, 0.92), (0.05, 0.5)),
    "floor_concrete": ("floor", ((150, 150, 148), (170, 168, 160), (130, 132, 135), (185, 180, 172), (120, 115, 110)),
                       (("noise", 0.7), ("grid", 0.2), ("solid", 0.1)), (0.85, 0.95), (0.3, 1.5)),
    "paint": ("wall", ((235, 233, 228), (240, 236, 220), (225, 230, 235), (230, 235, 225), (240, 225, 215),
                       (210, 215, 220), (245, 245, 240), (220, 210, 190), (200, 215, 200)),
              (("solid", 0.8), ("stripes", 0.1), ("noise", 0.1)), (0.88, 0.96), (0.1, 0.4)),
    "ceiling": ("ceiling", ((245, 245, 242), (235, 235, 230), (250, 248, 240), (225, 225, 225)),
                (("solid", 0.7), ("grid", 0.3)), (0.85, 0.95), (0.6, 1.2)),
    "door": ("door", ((200, 190, 175), (160, 120, 85), (235, 235, 230), (110, 80, 60), (90, 90, 95)),
             (("solid", 0.6), ("wood", 0.4)), (0.75, 0.9), (0.2, 0.5)),
}

_KIND_FAMILIES = {
    "floor": ("floor_wood", "floor_tile", "floor_carpet", "floor_concrete"),
    "wall": ("paint", "concrete"),
    "ceiling": ("ceiling",),
    "door": ("door", "wood"),
    "furniture": ("wood", "fabric", "metal", "ceramic"),
    "clutter": ("cardboard", "plastic"),
    "other": tuple(FAMILIES),
}


def _pick(rng: np.random.Generator, options):
    w = np.array([o[1] for o in options], float)
    return options[int(rng.choice(len(options), p=w / w.sum()))][0]


def sample_material(name: str, family: str, rng: np.random.Generator, kind: str | None = None) -> Material:
    """A Material named ``name`` drawn from ``family``'s palette and patterns (kind from the family)."""
    fkind, colors, patterns, pf, scale = FAMILIES[family]
    base = np.asarray(colors[int(rng.integers(0, len(colors)))], float)
    base = base * rng.uniform(0.9, 1.08) + rng.normal(0, 6, 3)
    base = np.clip(np.round(base), 0, 255).astype(int)
    factor = rng.uniform(*pf)
    pcol = np.clip(np.round(base * factor if base.mean() > 60 else base / max(factor, 0.5) + 20), 0, 255).astype(int)
    return Material(name, tuple(int(c) for c in base), _pick(rng, patterns), tuple(int(c) for c in pcol),
                    round(float(rng.uniform(*scale)), 3), kind or fkind)


def family_of(mat: Material) -> str:
    """The palette family of a material: from its name when it names one, else from its kind."""
    if mat.name in FAMILIES:
        return mat.name
    for fam in sorted(FAMILIES, key=len, reverse=True):
        if fam in mat.name.lower():
            return fam
    opts = _KIND_FAMILIES.get(mat.kind, _KIND_FAMILIES["other"])
    return opts[0]


def randomize_appearance(scene: Scene, rng: np.random.Generator | int, switch_prob: float = 0.35) -> Scene:
    """Re-texture ``scene``: new palette colours and patterns for every material, same geometry.

    rng: generator or seed. switch_prob: chance that a floor/wall/furniture material moves to another
    family of its kind (e.g. wood floor -> tiles). Face colours keep their ratio to their material's
    base colour (per-object shading survives) and each (material, colour) group gets its own small
    jitter. Returns a new Scene; ``geometry_hash()`` equals the input's.
    """
    seed = int(rng) if isinstance(rng, (int, np.integer)) else None
    rng = np.random.default_rng(rng) if seed is not None else rng
    new_mats = []
    for m in scene.materials:
        fam = family_of(m)
        opts = _KIND_FAMILIES.get(m.kind)
        if opts and m.kind in ("floor", "wall", "furniture") and rng.random() < switch_prob:
            fam = opts[int(rng.integers(0, len(opts)))]
        new_mats.append(sample_material(m.name, fam, rng, kind=m.kind))
    old_base = np.array([m.color for m in scene.materials], float)[scene.face_material]
    new_base = np.array([m.color for m in new_mats], float)[scene.face_material]
    ratio = np.clip((scene.face_colors.astype(float) + 10.0) / (old_base + 10.0), 0.4, 1.8)
    keys = scene.face_material.astype(np.int64) << 24 | (scene.face_colors.astype(np.int64) @ np.array([1 << 16, 1 << 8, 1]))
    _, inv = np.unique(keys, return_inverse=True)
    jitter = rng.normal(0.0, 6.0, (int(inv.max()) + 1, 3))
    colors = np.clip(np.round(new_base * ratio + jitter[inv.reshape(-1)]), 0, 255).astype(np.uint8)
    out = scene.with_appearance(colors, new_mats)
    info = dict(out.metadata.get("appearance", {}))
    info["randomized"] = int(info.get("randomized", 0)) + 1
    info["seed"] = seed
    out.metadata["appearance"] = info
    return out
