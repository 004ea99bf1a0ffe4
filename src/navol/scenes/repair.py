"""Repair and normalisation of imported scenes.

:func:`repair_scene` runs, in order:

1. **scale sanity**: the scene's size (without the outer ``scale_trim`` of its
   area: stray far geometry) is compared with a typical indoor storey
   (``target_extent`` across, ``target_height`` tall). When the mean log10 ratio
   is at least ``scale_log_threshold`` away, the nearest power of ten is reported
   as the suggested factor (a scene in centimetres -> 0.01, NavDP's InternScenes
   need exactly that) and applied when ``auto_scale`` is set. When it is not
   applied, the metric thresholds below are converted to the scene's apparent units;
2. **vertex merge**: vertices closer than ``merge_tol`` (grid snap) become one;
   unused vertices are dropped;
3. **degenerate faces** (repeated vertex or area < ``min_face_area``),
   **duplicate faces** (same three vertices in any order; the first is kept) and
   **outliers** (faces beyond the scene's trimmed box grown by its size and
   ``outlier_margin``: a model with a broken transform km away) are removed;
4. **winding and normals**: within every connected body (faces sharing manifold
   edges) the winding is made consistent, keeping the orientation of the
   majority of the body's area; closed (watertight) bodies are then turned so
   their normals face outward (positive volume). Open bodies keep their majority
   orientation: "outward" is undefined for them;
5. **floors and levels**: per level the floor is found from a histogram of
   upward-facing area by height over the level's whole mesh
   (:func:`navol.scenes.floors.find_floors`: the lowest peak holding a large share
   of that area; stray geometry below, table tops and ceilings do not win). A
   one-level input with several storeys (large peaks with walls on them, a storey
   height apart) is split into one level per storey when ``split_levels`` is set.
   The whole scene is shifted so level 0's floor is at z = 0, and every level's
   ``floor_z``, ``z_min``, ``z_max`` and bounds are recomputed. No floor ->
   :class:`SceneError` naming the source and the cause (or a warning when
   ``require_floor`` is false).

The :class:`RepairReport` (JSON-able) counts what changed; it is also stored in
the scene's ``metadata["repair"]``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from navol.config import check_range
from navol.errors import SceneError
from navol.scenes.floors import assign_levels, find_floors
from navol.scenes.scene import Level, Scene

logger = logging.getLogger(__name__)

__all__ = ["RepairConfig", "RepairReport", "repair_scene", "detect_floor", "suggest_scale",
           "orient_faces", "open_body_faces"]


@dataclass(frozen=True)
class RepairConfig:
    """Thresholds of :func:`repair_scene` (lengths in metres, areas in m^2)."""

    merge_tol: float = 1e-5  # vertices closer than this [m] are merged (grid snap); 0 disables
    min_face_area: float = 1e-10  # faces with a smaller area [m^2] are dropped as degenerate
    fix_normals: bool = True  # make winding consistent per body and closed bodies face outward
    floor_to_zero: bool = True  # shift the scene so level 0's floor is at z = 0
    require_floor: bool = True  # a level without a detectable floor is an error (else a warning)
    floor_normal_min: float = 0.9  # a floor triangle's normal z component is at least this
    floor_bin: float = 0.02  # histogram bin [m] of floor heights
    min_floor_area: float = 0.5  # least upward-facing area [m^2] that makes a floor
    floor_share: float = 0.5  # a height is a floor candidate when it holds this share of the largest
                              # up-facing peak's area; the lowest one with something standing on it is the floor
    floor_wall_share: float = 0.05  # a floor has at least this share of the vertical area below it
                                    # (within 0.9 storey_height) standing on it: wall tops and roofs do not
    split_levels: bool = True  # split a one-level input into one level per storey found
    storey_height: float = 2.0  # least height [m] between the floors of two levels
    level_share: float = 0.3  # an upper level's floor holds at least this share of level 0's floor area
    level_wall_share: float = 0.25  # and has at least this share of level 0's wall area standing on it
    scale_check: bool = True  # compare the scene's size with an indoor storey and report a factor
    auto_scale: bool = False  # apply the suggested scale factor
    target_extent: float = 10.0  # typical horizontal extent [m] of an indoor scene (scale check)
    target_height: float = 2.7  # typical storey height [m] (scale check)
    scale_log_threshold: float = 1.2  # report a factor when |mean log10(target/measured)| reaches this
    scale_trim: float = 0.01  # the scale check leaves out this share of the area at each end of every axis
                              # (a stray model far away)
    outlier_margin: float = 20.0  # faces farther than this [m] plus the scene's (trimmed) size beyond its
                                  # trimmed box are dropped (a model with a broken transform); 0 keeps all

    def __post_init__(self) -> None:
        check_range(self, "merge_tol", 0.0, 1.0)
        check_range(self, "min_face_area", 0.0)
        check_range(self, "floor_normal_min", 0.0, 1.0, lo_open=True)
        check_range(self, "floor_bin", 0.0, lo_open=True)
        check_range(self, "min_floor_area", 0.0)
        check_range(self, "floor_share", 0.0, 1.0, lo_open=True)
        check_range(self, "storey_height", 0.0, lo_open=True)
        check_range(self, "level_share", 0.0, 1.0)
        check_range(self, "floor_wall_share", 0.0, 1.0)
        check_range(self, "level_wall_share", 0.0)
        check_range(self, "target_extent", 0.0, lo_open=True)
        check_range(self, "target_height", 0.0, lo_open=True)
        check_range(self, "scale_log_threshold", 0.5)
        check_range(self, "scale_trim", 0.0, 0.25)
        check_range(self, "outlier_margin", 0.0)


@dataclass
class RepairReport:
    """What :func:`repair_scene` found and changed (JSON-able via :meth:`to_dict`)."""

    source: str
    faces_in: int = 0
    faces_out: int = 0
    vertices_in: int = 0
    vertices_out: int = 0
    merged_vertices: int = 0
    degenerate_faces: int = 0
    duplicate_faces: int = 0
    outlier_faces: int = 0  # faces far from the rest of the scene, dropped
    flipped_faces: int = 0
    closed_bodies: int = 0
    open_bodies: int = 0
    scale_suggested: float = 1.0  # factor that would bring the scene to indoor size (1 = fine)
    scale_applied: float = 1.0
    floor_z: list[float | None] = field(default_factory=list)  # per level, detected, before the shift [m]
    peaks: list[list[list[float]]] = field(default_factory=list)  # per input level: up-facing area peaks
                                                                   # [[z, area], ...] [m, m^2], largest first
    z_shift: float = 0.0  # added to every z [m]
    messages: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict of every field."""
        return dataclasses.asdict(self)

    def summary(self) -> str:
        """One line for logs."""
        return (f"{self.source}: {self.faces_in} -> {self.faces_out} faces (degenerate {self.degenerate_faces}, "
                f"duplicate {self.duplicate_faces}), merged {self.merged_vertices} vertices, flipped "
                f"{self.flipped_faces} faces, scale x{self.scale_applied:g} (suggested x{self.scale_suggested:g}), "
                f"{len(self.floor_z)} level(s), floors at {[None if z is None else round(z, 3) for z in self.floor_z]}, "
                f"z shift {round(self.z_shift, 4) + 0.0:+.3f} m")


# --------------------------------------------------------------------- pieces
def _trimmed_box(c: np.ndarray, w: np.ndarray, trim: float) -> tuple[np.ndarray, np.ndarray]:
    """(3,) low and high corners of points ``c`` (N, 3) between the ``trim`` and ``1 - trim``
    quantiles of their weights ``w`` (N,) along each axis."""
    lo, hi = np.empty(3), np.empty(3)
    total = max(float(w.sum()), 1e-300)
    for k in range(3):
        order = np.argsort(c[:, k], kind="stable")
        cw = np.cumsum(w[order]) / total
        lo[k] = c[order[min(int(np.searchsorted(cw, trim)), len(cw) - 1)], k]
        hi[k] = c[order[min(int(np.searchsorted(cw, 1 - trim)), len(cw) - 1)], k]
    return lo, hi


def _extent(v: np.ndarray, faces: np.ndarray | None, trim: float) -> np.ndarray:
    """(3,) extent of a mesh without its outliers: the trimmed box of the face centroids
    weighted by area (of the vertices without faces), scaled back to the whole share."""
    big = v.max(0) - v.min(0)
    if trim <= 0:
        return big
    if faces is None or len(faces) == 0:
        c, w = v, np.ones(len(v))
    else:
        t = v[faces]
        c, w = t.mean(axis=1), 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        if not w.sum() > 0:
            return big
    lo, hi = _trimmed_box(c, w, trim)
    out = hi - lo
    return np.where(out > 0, np.minimum(out / (1 - 2 * trim), big), big)


def suggest_scale(vertices: np.ndarray, cfg: RepairConfig = RepairConfig(), faces: np.ndarray | None = None) -> float:
    """Power-of-ten factor that brings a scene to indoor size, 1.0 when it already is.

    vertices: (V, 3) [file units], z up; faces: (F, 3) int, optional. Uses the
    horizontal extent against ``cfg.target_extent`` and, unless the scene is flat,
    the height against ``cfg.target_height``; the mean log10 ratio must reach
    ``cfg.scale_log_threshold``. The extent leaves out the outer ``cfg.scale_trim``
    of the area (of the vertices without faces) at each end, so one stray model far
    away does not make a scene look kilometres wide.
    """
    v = np.asarray(vertices, np.float64)
    ext = _extent(v, faces, cfg.scale_trim)
    horiz, height = float(max(ext[0], ext[1])), float(ext[2])
    logs = []
    if horiz > 0:
        logs.append(np.log10(cfg.target_extent / horiz))
    if height > 0.05 * max(horiz, 1e-30):
        logs.append(np.log10(cfg.target_height / height))
    if not logs:
        return 1.0
    m = float(np.mean(logs))
    return float(10.0 ** round(m)) if abs(m) >= cfg.scale_log_threshold else 1.0


def _group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of a (N, k) int64 array -> (group id per row (N,), first row of each group).

    Rows are packed into one int64 key when their value range allows (fast path),
    else compared lexicographically. Group ids follow the sorted order of the rows.
    """
    rows = np.ascontiguousarray(rows, np.int64)
    n, k = rows.shape
    lo = rows.min(axis=0) if n else np.zeros(k, np.int64)
    span = (rows.max(axis=0) - lo + 1) if n else np.ones(k, np.int64)
    if n and float(np.prod(span.astype(np.float64))) < 2.0 ** 62:
        key = np.zeros(n, np.int64)
        for j in range(k):
            key = key * span[j] + (rows[:, j] - lo[j])
        order = np.argsort(key, kind="stable")
        sk = key[order]
        new = np.concatenate([[True], sk[1:] != sk[:-1]]) if n else np.zeros(0, bool)
    else:
        order = np.lexsort(rows.T[::-1])
        sr = rows[order]
        new = np.concatenate([[True], (sr[1:] != sr[:-1]).any(axis=1)]) if n else np.zeros(0, bool)
    gid_sorted = np.cumsum(new) - 1
    gid = np.empty(n, np.int64)
    gid[order] = gid_sorted
    first = order[new]
    return gid, first


def _merge_vertices(v: np.ndarray, f: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Snap-merge vertices closer than ``tol`` and drop unused ones -> (v, f, merged count)."""
    used = np.unique(f)
    remap = np.full(len(v), -1, np.int64)
    if tol > 0:
        gid, first = _group_rows(np.floor(v[used] / tol + 0.5).astype(np.int64))
        remap[used] = gid
        new_v = v[used][first]
    else:
        remap[used] = np.arange(len(used))
        new_v = v[used]
    return new_v, remap[f], int(len(used) - len(new_v))


def _face_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def _bad_faces(v: np.ndarray, f: np.ndarray, min_area: float) -> tuple[np.ndarray, np.ndarray]:
    """Masks (F,) of degenerate faces and of duplicates of an earlier face."""
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    degenerate |= _face_areas(v, f) <= min_area
    dup = np.zeros(len(f), bool)
    keep = np.flatnonzero(~degenerate)
    if len(keep):
        _, first = _group_rows(np.sort(f[keep], axis=1))  # stable: the first occurrence is kept
        dup[keep] = True
        dup[keep[first]] = False
    return degenerate, dup


def _edge_pairs(f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Manifold adjacency: face pairs (a, b), whether they disagree in winding, and per-face open flag."""
    nf = len(f)
    e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
    fwd = e[:, 0] < e[:, 1]
    face = np.repeat(np.arange(nf), 3)
    gid, _ = _group_rows(np.sort(e, axis=1))
    cnt = np.bincount(gid)
    order = np.argsort(gid, kind="stable")
    c = cnt[gid[order]]
    two = order[c == 2].reshape(-1, 2)  # both occurrences of each manifold edge, adjacent after the sort
    a, b = face[two[:, 0]], face[two[:, 1]]
    disagree = fwd[two[:, 0]] == fwd[two[:, 1]]
    open_face = np.zeros(nf, bool)
    np.logical_or.at(open_face, face, cnt[gid] != 2)
    ok = a != b
    return a[ok], b[ok], disagree[ok], open_face


def open_body_faces(f: np.ndarray) -> np.ndarray:
    """(F,) bool: the faces of bodies (faces joined by manifold edges) that are not closed.

    f: (F, 3) int vertex indices (merged vertices: bodies are found by shared indices).
    A wall or cabinet built as a box is closed; a scanned wall, a one-sided plane or a
    box without its bottom is open.
    """
    f = np.asarray(f, np.int64)
    nf = len(f)
    if nf == 0:
        return np.zeros(0, bool)
    a, b, _, open_face = _edge_pairs(f)
    adj = sparse.coo_matrix((np.ones(2 * len(a)), (np.concatenate([a, b]), np.concatenate([b, a]))),
                            shape=(nf, nf)).tocsr()
    ncomp, label = csgraph.connected_components(adj, directed=False)
    return (np.bincount(label, weights=open_face.astype(float), minlength=ncomp) > 0)[label]


def orient_faces(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Consistent winding per body, majority orientation kept, closed bodies outward.

    v: (V, 3) float [m]; f: (F, 3) int. Returns (flip mask (F,) bool, closed bodies, open bodies).
    """
    nf = len(f)
    a, b, dis, open_face = _edge_pairs(f)
    w = np.where(dis, 2.0, 1.0)  # 1 = consistent neighbours, 2 = one of them must flip
    adj = sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))),
                            shape=(nf, nf)).tocsr()
    ncomp, label = csgraph.connected_components(adj, directed=False)
    roots = np.unique(label, return_index=True)[1]
    # a super-root joined to one face per body turns the forest into one BFS tree
    big = sparse.bmat([[adj, sparse.coo_matrix((np.ones(ncomp), (roots, np.zeros(ncomp, int))), (nf, 1))],
                       [sparse.coo_matrix((np.ones(ncomp), (np.zeros(ncomp, int), roots)), (1, nf)), None]]).tocsr()
    order, pred = csgraph.breadth_first_order(big, nf, directed=False, return_predecessors=True)
    order = order[1:]
    par = np.asarray(big[pred[order], order]).ravel() == 2.0
    flip = np.zeros(nf + 1, bool)
    pred_o = pred[order].tolist()
    par_l = par.tolist()
    fl = flip.tolist()
    for node, p, q in zip(order.tolist(), pred_o, par_l):
        fl[node] = fl[p] ^ q
    flip = np.asarray(fl[:nf], bool)
    area = _face_areas(v, f)
    flipped_area = np.bincount(label, weights=area * flip, minlength=ncomp)
    total_area = np.bincount(label, weights=area, minlength=ncomp)
    flip ^= (flipped_area > 0.5 * total_area)[label]  # keep the majority's orientation
    closed = np.bincount(label, weights=open_face.astype(float), minlength=ncomp) == 0
    ff = np.where(flip[:, None], f[:, ::-1], f)
    t = v[ff]
    vol = np.bincount(label, weights=np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0,
                      minlength=ncomp)
    flip ^= (closed & (vol < 0))[label]
    return flip, int(closed.sum()), int(ncomp - closed.sum())


def detect_floor(v: np.ndarray, f: np.ndarray, cfg: RepairConfig = RepairConfig(),
                 unit: float = 1.0) -> float | None:
    """Floor height of one level's faces (in the units of ``v``), or None if no floor is found.

    v: (V, 3) float, z up; f: (F, 3) int. The lowest height holding a large share
    of the upward-facing area (:func:`navol.scenes.floors.find_floors`); ``unit``:
    metres per unit of ``v`` (the config's lengths are metres).
    """
    found = find_floors(v, f, cfg, unit)
    return found.floors[0] if found.floors else None


# ------------------------------------------------------------------- pipeline
def _outliers(v: np.ndarray, f: np.ndarray, keep: np.ndarray, cfg: RepairConfig, unit: float) -> np.ndarray:
    """(F,) bool: faces whose centroid lies beyond the trimmed box of the scene (``scale_trim``)
    grown by its own size and by ``outlier_margin`` on every side (a model with a broken transform)."""
    t = v[f]
    c = t.mean(axis=1)
    w = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    lo, hi = _trimmed_box(c[keep], w[keep], cfg.scale_trim)
    grow = (hi - lo) + cfg.outlier_margin / unit
    return keep & ((c < lo - grow) | (c > hi + grow)).any(axis=1)


def _clean(scene: Scene, v: np.ndarray, cfg: RepairConfig, rep: RepairReport, unit: float):
    """Merge vertices, drop degenerate/duplicate faces; returns (v, f, keep mask over input faces)."""
    v, f, rep.merged_vertices = _merge_vertices(v, scene.faces.astype(np.int64), cfg.merge_tol / unit)
    degenerate, dup = _bad_faces(v, f, cfg.min_face_area / unit ** 2)
    rep.degenerate_faces, rep.duplicate_faces = int(degenerate.sum()), int(dup.sum())
    keep = ~(degenerate | dup)
    if not keep.any():
        raise SceneError(rep.source, "every face is degenerate (zero area)")
    if cfg.outlier_margin > 0:
        far = _outliers(v, f, keep, cfg, unit)
        rep.outlier_faces = int(far.sum())
        if rep.outlier_faces:
            c = v[f[far]].mean(axis=1)
            msg = (f"{rep.outlier_faces} faces far from the rest of the scene dropped (centroids up to "
                   f"{np.abs(c).max():.4g} units from the origin)")
            rep.messages.append(msg)
            logger.warning("%s: %s", rep.source, msg)
        keep &= ~far
    f = f[keep]
    used, f = np.unique(f, return_inverse=True)
    return v[used], f.reshape(-1, 3), keep


def _find(scene: Scene, v: np.ndarray, f: np.ndarray, flevel: np.ndarray, cfg: RepairConfig,
          rep: RepairReport, unit: float) -> tuple[list[float | None], np.ndarray, list[str]]:
    """Floors per input level -> (floor per output level, output face levels, output level names).

    A one-level input whose mesh holds several storeys is split (``cfg.split_levels``).
    """
    floors: list[float | None] = []
    names = [lv.name for lv in scene.levels]
    for i, lv in enumerate(scene.levels):
        sel = flevel == i
        if not sel.any():
            floors.append(None)
            continue
        found = find_floors(v, f[sel], cfg, unit)
        rep.peaks.append([[round(p.z * unit, 4), round(p.area * unit ** 2, 3)] for p in found.peaks[:8]])
        if not found.floors:
            msg = f"no floor found in level {lv.name!r}: {found.problem}"
            if cfg.require_floor:
                raise SceneError(rep.source, msg)
            rep.messages.append(msg)
            logger.warning("%s: %s", rep.source, msg)
            floors.append(None)
            continue
        if len(scene.levels) == 1 and cfg.split_levels and len(found.floors) > 1:
            flevel = assign_levels(v, f, found.floors, 0.05 / unit)
            names = [f"{lv.name}/{k}" if lv.name != "0" else str(k) for k in range(len(found.floors))]
            msg = (f"{len(found.floors)} storeys found (floors at "
                   f"{', '.join(f'{z * unit:.2f}' for z in found.floors)} m): one level each")
            rep.messages.append(msg)
            logger.info("%s: %s", rep.source, msg)
            return list(found.floors), flevel, names
        floors.append(found.floors[0])
    return floors, flevel, names


def _levels(scene: Scene, v: np.ndarray, f: np.ndarray, flevel: np.ndarray, cfg: RepairConfig,
            rep: RepairReport, unit: float) -> tuple[list[Level], float, np.ndarray]:
    """Detected floors -> new levels, the z shift that puts level 0's floor at 0, and face levels."""
    floors, flevel, names = _find(scene, v, f, flevel, cfg, rep, unit)
    rep.floor_z = floors
    base = floors[0] if floors and floors[0] is not None else None
    shift = (0.0 - base) if (cfg.floor_to_zero and base is not None) else 0.0
    levels = []
    for i, name in enumerate(names):
        sel = flevel == i
        old = scene.levels[i] if len(names) == len(scene.levels) else scene.levels[0]
        fz = _um(floors[i] + shift, "round") if floors[i] is not None else old.floor_z + shift
        if sel.any():
            pts = v[np.unique(f[sel])]
            lo, hi = pts.min(0), pts.max(0)
            levels.append(Level(name, fz, min(_um(lo[2] + shift, "floor"), fz), max(_um(hi[2] + shift, "ceil"), fz),
                                (_um(lo[0], "floor"), _um(lo[1], "floor"), _um(hi[0], "ceil"), _um(hi[1], "ceil"))))
        else:
            levels.append(Level(name, fz, min(old.z_min + shift, fz), max(old.z_max + shift, fz), old.bounds))
    return levels, shift, flevel


def _um(x: float, how: str) -> float:
    """``x`` [m] on a micrometre grid (floor / ceil keep level extents containing their vertices)."""
    return float(getattr(np, how)(float(x) * 1e6) / 1e6) + 0.0


def repair_scene(scene: Scene, source: str = "<scene>",
                 cfg: RepairConfig = RepairConfig()) -> tuple[Scene, RepairReport]:
    """Clean and normalise ``scene`` (see the module docstring); returns (new scene, report).

    ``source`` names the file in errors and in the report. The input is not modified.
    Raises :class:`SceneError` (naming ``source``) when no floor is found and
    ``cfg.require_floor`` is set, or when nothing but degenerate faces remains.
    """
    rep = RepairReport(source=str(source), faces_in=scene.num_triangles, vertices_in=int(len(scene.vertices)))
    v = scene.vertices.astype(np.float64)
    if cfg.scale_check:
        rep.scale_suggested = suggest_scale(v, cfg, scene.faces)
        if rep.scale_suggested != 1.0:
            msg = (f"scene size suggests wrong units: extent {np.ptp(v, axis=0).round(3).tolist()}; "
                   f"suggested scale factor {rep.scale_suggested:g}")
            rep.messages.append(msg + ("" if cfg.auto_scale else " (not applied; set auto_scale)"))
            logger.warning("%s: %s", source, rep.messages[-1])
            if cfg.auto_scale:
                rep.scale_applied = rep.scale_suggested
                v = v * rep.scale_applied
    unit = rep.scale_suggested / rep.scale_applied  # metres per unit of v, as far as we can tell
    v, f, keep = _clean(scene, v, cfg, rep, unit)
    fmat, fcol, flevel = scene.face_material[keep], scene.face_colors[keep], scene.face_level[keep]
    if cfg.fix_normals:
        flip, rep.closed_bodies, rep.open_bodies = orient_faces(v, f)
        f = np.where(flip[:, None], f[:, ::-1], f)
        rep.flipped_faces = int(flip.sum())
    levels, shift, flevel = _levels(scene, v, f, flevel, cfg, rep, unit)
    v[:, 2] += shift
    rep.z_shift = float(shift)
    rep.faces_out, rep.vertices_out = int(len(f)), int(len(v))
    meta = dict(scene.metadata)
    meta["repair"] = {k: val for k, val in rep.to_dict().items() if k != "messages"}
    out = Scene(v.astype(np.float32), f.astype(np.int32), fmat, fcol, flevel, list(scene.materials), levels, meta)
    logger.info("%s", rep.summary())
    return out, rep
