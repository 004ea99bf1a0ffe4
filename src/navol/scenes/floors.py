"""Floors and levels of a mesh from its up-facing area by height.

An imported mesh says nothing about where its floor is. The floor is what holds
most of the walkable, upward-facing area, so :func:`find_floors` histograms the
area of upward-facing triangles (normal z >= ``floor_normal_min``) by height over
the whole mesh (bins of ``floor_bin``, each summed with its two neighbours) and
takes its peaks:

* a peak is a **floor candidate** when it holds at least ``floor_share`` of the
  largest peak's area (and at least ``min_floor_area``);
* the **floor** (level 0) is the lowest candidate that is not a top: the
  vertical area standing on it (band ``[z + 0.1, z + storey_height * 0.9]``) is
  at least ``floor_wall_share`` of that in the same band below it (wall tops,
  roofs and table tops have walls or legs below and nothing above). Stray geometry below the floor
  (wall bottoms, a basement stub, a lost object) holds little area and is never a
  candidate; a table top holds less area than the floor (even a partial scanned
  floor) and lies above it, so it is never the lowest candidate; a ceiling faces
  down and is not counted at all; a roof slab lies above the floor;
* further **levels** are higher candidates at least ``storey_height`` above the
  previous level that hold ``level_share`` of the floor's area and have walls
  standing on them: vertical area in their band of at least ``level_wall_share``
  of that in the floor's band. A roof top (nothing
  standing on it) is not a level.

The result is a :class:`FloorSearch` with every peak (for reports) and the level
floor heights, bottom first. Lengths in the mesh's units; ``unit`` converts the
config's metres.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FloorPeak", "FloorSearch", "find_floors", "assign_levels"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FloorPeak:
    """A peak of the up-facing area histogram: height z [mesh units] (area-weighted mean of its
    bins) and the up-facing area [mesh units^2] within one bin of it."""

    z: float
    area: float


@dataclass
class FloorSearch:
    """What :func:`find_floors` found.

    peaks: every peak holding at least ``min_floor_area``, by decreasing area;
    floors: level floor heights [mesh units], bottom first (empty: no floor);
    up_area: total up-facing area [mesh units^2]; problem: why no floor was found (or "").
    """

    peaks: list[FloorPeak] = field(default_factory=list)
    floors: list[float] = field(default_factory=list)
    up_area: float = 0.0
    problem: str = ""


def _face_geometry(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per face: area (F,), unit normal z (F,), centroid z (F,), (F, 2) min/max z."""
    t = v[f].astype(np.float64)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area2 = np.linalg.norm(n, axis=1)
    nz = np.divide(n[:, 2], area2, out=np.zeros(len(f)), where=area2 > 0)
    zs = t[:, :, 2]
    return 0.5 * area2, nz, zs.mean(axis=1), np.stack([zs.min(axis=1), zs.max(axis=1)], 1)


def _peaks(z: np.ndarray, area: np.ndarray, binw: float, min_area: float) -> list[FloorPeak]:
    """Peaks of the area histogram (3-bin windows), greedily, each at least 3 bins from a bigger one."""
    z0 = float(z.min())
    idx = ((z - z0) / binw).astype(np.int64)
    hist = np.bincount(idx, weights=area)
    win = hist.copy()
    win[1:] += hist[:-1]
    win[:-1] += hist[1:]
    out: list[FloorPeak] = []
    taken = np.zeros(len(win), bool)
    for b in np.argsort(-win, kind="stable"):
        if win[b] < min_area:
            break
        if taken[b]:
            continue
        taken[max(b - 3, 0):b + 4] = True
        near = np.abs(idx - b) <= 1
        out.append(FloorPeak(float(np.average(z[near], weights=area[near])), float(area[near].sum())))
    return out


def _wall_area(nz: np.ndarray, area: np.ndarray, zr: np.ndarray, lo: float, hi: float) -> float:
    """Area of vertical faces (|nz| < 0.2) within the height band [lo, hi], by overlap of z ranges."""
    vert = np.abs(nz) < 0.2
    a, r = area[vert], zr[vert]
    span = np.maximum(r[:, 1] - r[:, 0], 1e-12)
    overlap = np.clip(np.minimum(r[:, 1], hi) - np.maximum(r[:, 0], lo), 0.0, None)
    return float((a * overlap / span).sum())


def find_floors(v: np.ndarray, f: np.ndarray, cfg, unit: float = 1.0) -> FloorSearch:
    """Floor and level heights of a mesh (see the module docstring).

    v: (V, 3) float vertices [mesh units], z up; f: (F, 3) int faces; cfg: a
    :class:`navol.scenes.repair.RepairConfig` (its floor_* / level_* / storey_height
    fields, in metres); unit: metres per mesh unit.
    """
    binw, min_area = cfg.floor_bin / unit, cfg.min_floor_area / unit ** 2
    storey = cfg.storey_height / unit
    out = FloorSearch()
    if len(f) == 0:
        out.problem = "the level has no triangles"
        return out
    area, nz, zc, zr = _face_geometry(v, f)
    up = nz >= cfg.floor_normal_min
    out.up_area = float(area[up].sum())
    if not up.any():
        out.problem = f"no upward-facing surface (normal z >= {cfg.floor_normal_min:g})"
        return out
    out.peaks = _peaks(zc[up], area[up], binw, min_area)
    if not out.peaks:
        out.problem = (f"no horizontal surface holds {cfg.min_floor_area:g} m^2 (all upward-facing area: "
                       f"{out.up_area * unit ** 2:.2f} m^2)")
        return out
    need = max(min_area, cfg.floor_share * out.peaks[0].area)
    cands = sorted((p for p in out.peaks if p.area >= need), key=lambda p: p.z)
    band = (0.1 / unit, 0.9 * storey)
    walls = [_wall_area(nz, area, zr, p.z + band[0], p.z + band[1]) for p in cands]
    below = [_wall_area(nz, area, zr, p.z - band[1], p.z - band[0]) for p in cands]
    ok = [w >= cfg.floor_wall_share * b or b < min_area for w, b in zip(walls, below)]
    if not any(ok):
        out.problem = ("nothing stands on the largest upward-facing surfaces (at z = "
                       f"{', '.join(f'{p.z * unit:.2f}' for p in cands[:4])} m): no walls or furniture rise "
                       "from them, so they are tops (of walls, a roof), not a floor")
        return out
    k0 = ok.index(True)
    floor = cands[k0]
    floors = [floor.z]
    for p, w in zip(cands[k0 + 1:], walls[k0 + 1:]):
        if p.z - floors[-1] < storey or p.area < cfg.level_share * floor.area:
            continue
        if w >= cfg.level_wall_share * walls[k0] and w > 0:
            floors.append(p.z)
        else:
            logger.debug("surface at z = %.3f (%.1f units^2) has no walls standing on it: not a level", p.z, p.area)
    out.floors = floors
    return out


def assign_levels(v: np.ndarray, f: np.ndarray, floors: list[float], tol: float) -> np.ndarray:
    """(F,) int16 level of every face given level floor heights (bottom first) [mesh units].

    A face belongs to the highest level whose floor lies at most ``tol`` above its
    centroid; down-facing faces (ceilings) within ``tol`` above a floor belong to
    the level below it. Faces below the lowest floor belong to level 0.
    """
    _, nz, zc, _ = _face_geometry(v, f)
    edges = np.asarray(floors[1:], np.float64)
    key = np.where(nz < -0.5, zc - tol, zc + tol)
    return np.searchsorted(edges, key, side="right").astype(np.int16)
