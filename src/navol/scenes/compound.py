"""Compound scenes: several scenes stacked vertically in one asset (the paper's trick).

One ray-cast structure then serves environments in many scenes: env ``i``
renders level ``k`` and its rays are bounded to that level's ``[z_min, z_max]``,
which never overlaps another level. Input ``i`` is shifted so its level 0 floor
lands at ``z = i * spacing`` (x, y unchanged); each input level becomes one
output level (named after the input; ``name/level`` when an input has several).
Every input must fit its slot: its top must stay at least ``min_gap`` below the
bottom of the next input. The requested spacing is the least one: with
``fit="grow"`` (the default) it grows (to a multiple of 0.5 m, see
:func:`fit_spacing`) until every input fits, so a tall real scene (a 10 m
warehouse) stacks like any other; with ``fit="error"`` a :class:`SceneError`
names the scene that does not fit.

Materials are merged (equal materials shared; same name but different
properties renamed ``name@scene``); ``metadata["compound"]`` lists the
spacing and every source's name, content hash, z offset and level range.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, Sequence

import numpy as np

from navol.errors import SceneError
from navol.scenes.scene import Level, Material, Scene

logger = logging.getLogger(__name__)

__all__ = ["stack_scenes", "unstack", "fit_spacing", "FIT_MODES"]

#: What :func:`stack_scenes` does when a scene does not fit the spacing asked for.
FIT_MODES = ("grow", "error")
#: Grown spacings are rounded up to a multiple of this [m].
SPACING_STEP = 0.5


def _merge_materials(scenes: Sequence[Scene], names: Sequence[str]) -> tuple[list[Material], list[np.ndarray]]:
    """Merged material list and, per scene, the (M_i,) int32 map old index -> merged index."""
    merged: list[Material] = []
    index: dict[Material, int] = {}
    taken: set[str] = set()
    maps = []
    for s, name in zip(scenes, names):
        m = np.empty(len(s.materials), np.int32)
        for j, mat in enumerate(s.materials):
            if mat not in index:
                out = dataclasses.replace(mat, name=f"{mat.name}@{name}") if mat.name in taken else mat
                index[mat] = len(merged)
                merged.append(out)
                taken.add(out.name)
            m[j] = index[mat]
        maps.append(m)
    return merged, maps


def _z_range(s: Scene) -> tuple[float, float]:
    lo = min(float(s.vertices[:, 2].min()), min(lv.z_min for lv in s.levels))
    hi = max(float(s.vertices[:, 2].max()), max(lv.z_max for lv in s.levels))
    return lo, hi


def fit_spacing(scenes: Sequence[Scene], spacing: float, min_gap: float = 0.5) -> float:
    """The least spacing [m] >= ``spacing`` at which every scene fits its slot with ``min_gap``.

    ``spacing`` itself when the scenes fit; else the needed spacing rounded up to a
    multiple of :data:`SPACING_STEP`. Needed: each scene's height (below-floor
    part included) plus the gap, and each scene's top above its floor minus the
    next scene's bottom below its own floor, plus the gap.
    """
    rel = [(lo - s.levels[0].floor_z, hi - s.levels[0].floor_z) for s, (lo, hi) in
           zip(scenes, (_z_range(s) for s in scenes))]
    need = max(hi - lo for lo, hi in rel) + min_gap
    for (_, hi), (lo_next, _) in zip(rel[:-1], rel[1:]):
        need = max(need, hi - lo_next + min_gap)
    if need <= spacing:
        return float(spacing)
    return float(np.ceil((need + 1e-6) / SPACING_STEP) * SPACING_STEP)


def _check_fit(scenes: Sequence[Scene], names: Sequence[str], spacing: float, min_gap: float) -> list[float]:
    """Per-scene z offsets; raises SceneError naming a scene that does not fit its slot."""
    offsets = [i * spacing - s.levels[0].floor_z for i, s in enumerate(scenes)]
    ranges = [(lo + o, hi + o) for (lo, hi), o in zip((_z_range(s) for s in scenes), offsets)]
    for i, ((lo, hi), s) in enumerate(zip(ranges, scenes)):
        height = hi - lo
        if height > spacing - min_gap:
            raise SceneError(names[i], f"is {height:.3f} m tall (from {lo - offsets[i]:.3f} to "
                                       f"{hi - offsets[i]:.3f} m): it does not fit spacing {spacing:g} m "
                                       f"with a {min_gap:g} m gap")
        if i + 1 < len(ranges) and hi + min_gap > ranges[i + 1][0]:
            raise SceneError(names[i], f"reaches {hi - offsets[i]:.3f} m above its floor but scene "
                                       f"{names[i + 1]!r} starts {ranges[i + 1][0] - (i + 1) * spacing:.3f} m "
                                       f"relative to its own floor: they overlap at spacing {spacing:g} m")
    return offsets


def stack_scenes(scenes: Sequence[Scene], spacing: float = 10.0, names: Sequence[str] | None = None,
                 min_gap: float = 0.5, fit: str = "grow") -> Scene:
    """Stack ``scenes`` vertically into one compound Scene (see the module docstring).

    spacing: least vertical distance [m] between consecutive floors; min_gap: least
    empty height [m] between one scene's top and the next one's bottom; fit: ``"grow"``
    (the spacing grows until every scene fits; the one used is in
    ``metadata["compound"]["spacing"]``) or ``"error"`` (a scene that does not fit is a
    :class:`SceneError` naming it).
    Output: vertices (sum V_i, 3) float32 [m], ``face_level`` set per input level,
    levels with ``floor_z = i * spacing + (input floor - input level 0 floor)``.
    """
    scenes = list(scenes)
    if not scenes:
        raise SceneError("<stack>", "no scenes to stack")
    names = [str(n) for n in names] if names is not None else [
        str(s.metadata.get("name") or s.metadata.get("source") or f"scene{i}") for i, s in enumerate(scenes)]
    if len(names) != len(scenes):
        raise SceneError("<stack>", f"{len(names)} names for {len(scenes)} scenes")
    if len(set(names)) != len(names):
        names = [f"{n}#{i}" for i, n in enumerate(names)]
    if not (np.isfinite(spacing) and spacing > 0):
        raise SceneError("<stack>", f"spacing must be > 0, got {spacing}")
    if fit not in FIT_MODES:
        raise SceneError("<stack>", f"fit must be one of {FIT_MODES}, got {fit!r}")
    if fit == "grow":
        grown = fit_spacing(scenes, spacing, min_gap)
        if grown > spacing:
            tall = max(range(len(scenes)), key=lambda i: float(np.ptp(_z_range(scenes[i]))))
            logger.info("stacking spacing grows from %g m to %g m to fit %s (%.2f m tall)", spacing, grown,
                        names[tall], float(np.ptp(_z_range(scenes[tall]))))
        spacing = grown
    offsets = _check_fit(scenes, names, spacing, min_gap)
    materials, mat_maps = _merge_materials(scenes, names)
    verts, faces, fmat, fcol, flev, levels, sources = [], [], [], [], [], [], []
    nv = 0
    for s, name, off, mmap in zip(scenes, names, offsets, mat_maps):
        v = s.vertices.astype(np.float64)
        v[:, 2] += off
        verts.append(v)
        faces.append(s.faces.astype(np.int64) + nv)
        fmat.append(mmap[s.face_material])
        fcol.append(s.face_colors)
        flev.append(s.face_level.astype(np.int64) + len(levels))
        first = len(levels)
        for lv in s.levels:
            lname = name if len(s.levels) == 1 else f"{name}/{lv.name}"
            levels.append(Level(lname, lv.floor_z + off, lv.z_min + off, lv.z_max + off, lv.bounds))
        sources.append({"name": name, "hash": s.content_hash(), "z_offset": float(off),
                        "levels": [first, len(levels)], "metadata": s.metadata})
        nv += len(v)
    meta: dict[str, Any] = {"name": "compound", "compound": {"spacing": float(spacing), "sources": sources}}
    out = Scene(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32),
                np.concatenate(fmat), np.concatenate(fcol), np.concatenate(flev).astype(np.int16),
                materials, levels, meta)
    logger.info("stacked %d scenes (%d levels, %d triangles) at %g m spacing", len(scenes), len(levels),
                out.num_triangles, spacing)
    return out


def unstack(scene: Scene, level: int | str) -> Scene:
    """The faces of one level as their own Scene, moved back to their source's original height.

    Materials are compacted to those used; the z offset comes from
    ``metadata["compound"]`` when present (else the level is left in place).
    """
    i = scene.level_index(level)
    sel = scene.face_level == i
    if not sel.any():
        raise SceneError(scene.levels[i].name, "level has no faces")
    used, f = np.unique(scene.faces[sel], return_inverse=True)
    mats_used, fm = np.unique(scene.face_material[sel], return_inverse=True)
    off, meta = 0.0, {}
    for src in scene.metadata.get("compound", {}).get("sources", []):
        if src["levels"][0] <= i < src["levels"][1]:
            off, meta = float(src["z_offset"]), dict(src.get("metadata", {}))
    v = scene.vertices[used].astype(np.float64)
    v[:, 2] -= off
    lv = scene.levels[i]
    new_level = Level(lv.name.split("/")[-1] if "/" in lv.name else "0", lv.floor_z - off, lv.z_min - off,
                      lv.z_max - off, lv.bounds)
    return Scene(v.astype(np.float32), f.reshape(-1, 3), fm.reshape(-1), scene.face_colors[sel],
                 np.zeros(int(sel.sum()), np.int16), [scene.materials[k] for k in mats_used], [new_level], meta)
