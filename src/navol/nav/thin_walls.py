"""Thin walls: open vertical surfaces that the walkable map's downward rays never hit.

A wall modelled as a closed box has a top face that a downward ray meets, so the
floor under it is inside a solid. A wall that is a single surface (a scan, a
one-sided plane, a panel) has no top: rays parallel to it pass beside it, and
the floor on both sides would join through it. :func:`thin_wall_overhead`
slices every steep face of an *open* body (faces joined by manifold edges that
do not close; closed solids are seen by the rays already) with horizontal
planes every ``HEIGHT_STEP`` from just above the floor up to ``TOP`` above it,
samples each slice every half cell and, per cell, keeps the lowest slice height
above the cell's floor by more than ``max_step_height``: the free height under
the surface there (to ``HEIGHT_STEP``). The walkable map takes the smaller of it
and the ray-cast overhead, so a thin wall from the floor up blocks every agent
and a panel hanging from 1.5 m blocks only taller ones.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["thin_wall_overhead", "HEIGHT_STEP", "TOP"]

#: Vertical spacing [m] of the slicing planes.
HEIGHT_STEP = 0.1
#: Highest slicing plane above the level's floor [m] (thin surfaces higher up do not limit the overhead).
TOP = 2.0


def _slice(tris: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments (S, 2) start and end xy where the triangles (M, 3, 3) cross the plane at height z."""
    a, b = tris, np.roll(tris, -1, axis=1)  # edges (p0 p1), (p1 p2), (p2 p0)
    za, zb = a[:, :, 2], b[:, :, 2]
    cross = (za - z) * (zb - z) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, (z - za) / (zb - za), 0.0)
    pts = a[:, :, :2] + t[:, :, None] * (b[:, :, :2] - a[:, :, :2])
    two = cross.sum(axis=1) == 2
    first = np.argmax(cross, axis=1)
    second = 2 - np.argmax(cross[:, ::-1], axis=1)
    rows = np.flatnonzero(two)
    return pts[rows, first[rows]], pts[rows, second[rows]]


def _points(p: np.ndarray, q: np.ndarray, step: float) -> np.ndarray:
    """(P, 2) points along segments p -> q (S, 2), at most ``step`` apart, both ends included."""
    n = np.ceil(np.linalg.norm(q - p, axis=1) / step).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(n)), n)
    k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    t = (k / np.maximum(n[seg] - 1, 1))[:, None]
    return p[seg] + t * (q[seg] - p[seg])


def thin_wall_overhead(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, floor_height: np.ndarray,
                       resolution: float, floor_z: float, max_slope_deg: float, max_step_height: float) -> np.ndarray:
    """(H, W) float32 free height [m] under the thin walls crossing each cell (inf: none).

    vertices: (V, 3) float [m]; faces: (F, 3) int of one level; origin: (2,) world xy of
    cell [0, 0]'s centre; floor_height: (H, W) float32 world z of each cell's floor (NaN:
    none, skipped); floor_z: the level's floor [m]; a face is steep when its normal is more
    than ``max_slope_deg`` from +z.
    """
    from navol.scenes.repair import open_body_faces

    h, w = floor_height.shape
    out = np.full((h, w), np.inf, np.float32)
    f = np.asarray(faces, np.int64)
    tris = np.asarray(vertices, np.float64)[f]
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    nz = np.abs(nrm[:, 2]) / np.maximum(np.linalg.norm(nrm, axis=1), 1e-12)
    zlo, zhi = tris[:, :, 2].min(axis=1), tris[:, :, 2].max(axis=1)
    sel = (nz < math.cos(math.radians(max_slope_deg))) & (zhi > floor_z + max_step_height) & (zlo < floor_z + TOP)
    if not sel.any():
        return out
    sel[sel] = open_body_faces(f)[sel]
    tris = tris[sel]
    for z in floor_z + np.arange(max_step_height + 0.01, TOP + 1e-9, HEIGHT_STEP):
        p, q = _slice(tris, float(z))
        if len(p) == 0:
            continue
        pts = _points(p, q, 0.5 * resolution)
        j = np.rint((pts[:, 0] - origin[0]) / resolution).astype(np.int64)
        i = np.rint((pts[:, 1] - origin[1]) / resolution).astype(np.int64)
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        i, j = i[inside], j[inside]
        rel = (z - floor_height[i, j]).astype(np.float32)
        ok = np.isfinite(rel) & (rel > max_step_height + 1e-6)
        np.minimum.at(out, (i[ok], j[ok]), rel[ok])
    return out
