"""Shortest paths from many poses at once: descent on goal fields, then string pulling.

Descent: from each agent's cell, step to the 8-neighbour of steepest decrease of
its goal field (the fast-marching field has no local minima, every cell has a
smaller upwind neighbour) until the goal's cell or a step budget is reached.
String pulling: the descent polyline is reduced to its keypoints by greedy
line-of-sight on the free grid — from each keypoint, the farthest descent point
still visible (binary search, all agents at once) becomes the next keypoint. The
result is the sparse "raw NavMesh path" of the paper: start, corners, end.

Every function is batched over N agents through a :class:`GridBatch`; arrays are
padded per agent with their last valid entry and come with per-agent counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navol.errors import InputError
from navol.nav.goal_field import GoalField, GoalFieldConfig
from navol.nav.grid_batch import NEIGHBOURS, STOP, GridBatch
from navol.nav.walkable import WalkableMap

__all__ = ["Descent", "Polylines", "single_batch", "raw_paths", "snap_to_free", "visible", "tighten", "densify", "descend", "string_pull", "polyline_lengths",
           "sample_polyline", "geodesic_distance"]


@dataclass
class Descent:
    """Descent paths of N agents.

    points: (N, S, 2) float64 world xy [m]: the start, then visited cell centres, then the
    goal if reached (padded with the last point); count: (N,) int64 valid points;
    reached: (N,) bool, the path ends at the goal.
    """

    points: np.ndarray
    count: np.ndarray
    reached: np.ndarray


@dataclass
class Polylines:
    """N padded polylines: points (N, P, 2) float64 world xy [m], count (N,) int64 valid points."""

    points: np.ndarray
    count: np.ndarray

    def corners(self, merge_dist: float = 0.0) -> np.ndarray:
        """(N,) int64 corners: interior vertices, where consecutive interior vertices closer
        than ``merge_dist`` [m] count as one corner (a grid path wraps a rounded, inflated
        obstacle corner with several close vertices)."""
        n, p, _ = self.points.shape
        interior = np.maximum(self.count - 2, 0)
        if merge_dist <= 0 or p < 4:
            return interior
        d = np.diff(self.points, axis=1)
        gap = np.hypot(d[..., 0], d[..., 1])[:, 1:-1]  # between vertices k and k+1, k = 1..p-3
        k = np.arange(1, p - 2)[None, :]
        pair = (k + 1 <= self.count[:, None] - 2) & (gap < merge_dist)
        return interior - pair.sum(axis=1)


def single_batch(wmap, field, n: int) -> GridBatch:
    """A :class:`GridBatch` of ``n`` agents sharing one map and one goal field (no bank needed)."""
    h, w = wmap.shape
    z = np.zeros(n, np.int64)
    return GridBatch(np.full(n, h, np.int64), np.full(n, w, np.int64), np.full(n, wmap.resolution),
                     np.tile(wmap.origin, (n, 1)), np.ascontiguousarray(field.values, np.float32).reshape(-1), z,
                     np.ascontiguousarray(wmap.clearance, np.float32).reshape(-1), z.copy(),
                     np.full(n, wmap.agent_radius), field.descent_dirs.reshape(-1), z.copy())


def densify(lines: Polylines, step: float) -> Descent:
    """Resample polylines every ``step`` [m] into a dense :class:`Descent`-like point path."""
    length = polyline_lengths(lines)
    m = int(np.ceil(float(length.max()) / step)) + 1 if length.size else 1
    s = np.minimum(np.arange(m)[None, :] * step, length[:, None])
    xy, _ = sample_polyline(lines.points, s)
    count = np.minimum(np.ceil(length / step - 1e-9).astype(np.int64) + 1, m)
    xy[np.arange(len(count)), count - 1] = lines.points[np.arange(len(count)), lines.count - 1]
    return Descent(xy, count, np.ones(len(count), bool))


def raw_paths(wmap, field, starts: np.ndarray, max_length: float, step_cells: float = 0.5,
              max_keypoints: int = 256, exact: bool = True, refine: int = 2) -> tuple[Polylines, np.ndarray]:
    """Full raw keypoint paths from (N, 2) free world starts to ``field``'s goal on ``wmap``.

    max_length: longest path to follow [m]; exact: sub-cell line of sight and
    :func:`tighten`, then ``refine`` rounds of re-pulling the densified result (frees the
    keypoints from the descent's cells; shortest-path lengths within ~0.5 % of exact).
    Returns the polylines and (N,) bool reached.
    """
    starts = np.asarray(starts, np.float64).reshape(-1, 2)
    n = starts.shape[0]
    grids = single_batch(wmap, field, n)
    goal = np.tile(field.goal, (n, 1))
    desc = descend(grids, starts, goal, int(np.ceil(1.5 * max_length / wmap.resolution)) + 4)
    lines = string_pull(grids, desc, max_keypoints, step_cells, bilinear=exact)
    if exact:
        lines = tighten(grids, lines, step_cells=step_cells)
        for _ in range(refine):
            dense = densify(lines, step_cells * wmap.resolution)
            lines = tighten(grids, string_pull(grids, dense, max_keypoints, step_cells, bilinear=True),
                            step_cells=step_cells)
    return lines, desc.reached


def snap_to_free(grids: GridBatch, xy: np.ndarray, max_dist: float) -> tuple[np.ndarray, np.ndarray]:
    """Move each (N, 2) world point off obstacles: ascend the clearance until free.

    Points already free are kept. Returns (N, 2) float64 points and (N,) bool success
    (free within ``max_dist`` [m]).
    """
    p = np.array(xy, dtype=np.float64)
    ok = grids.free_at(p)
    bad = np.nonzero(~ok)[0]
    if bad.size == 0 or max_dist <= 0:
        return p, ok
    sub = grids.take(bad)
    q = p[bad].copy()
    step = 0.5 * sub.res[:, None]
    done = np.zeros(bad.size, bool)
    for _ in range(int(np.ceil(max_dist / (0.5 * grids.res.min()))) + 1):
        u = sub.clearance_gradient(q)
        q = np.where(done[:, None], q, q + step * u)
        done |= sub.free_at(q)
        if done.all():
            break
    moved = np.hypot(*(q - p[bad]).T) <= max_dist + 1e-9
    ok[bad] = done & moved
    p[bad] = np.where(ok[bad][:, None], q, p[bad])
    return p, ok


def descend(grids: GridBatch, start: np.ndarray, goal: np.ndarray, max_steps: int) -> Descent:
    """Steepest 8-neighbour descent of every agent's goal field, following the fields'
    precomputed descent codes (``grids.dir_flat``, see :attr:`GoalField.descent_dirs`).

    start: (N, 2) world xy [m] on free space (see :func:`snap_to_free`); goal: (N, 2)
    world xy [m]; max_steps: cell steps per agent. Stops where a cell has no lower
    neighbour (the goal's cell: then the goal is appended; an unreachable start: a single
    point, ``reached`` False) or at the budget.
    """
    n = start.shape[0]
    si, sj, _ = grids.cell(start)
    gi, gj, _ = grids.cell(goal)
    w = grids.width
    nb = np.zeros((n, 9), np.int64)  # flat offsets of the 8 moves and of STOP (no move)
    nb[:, :8] = NEIGHBOURS[None, :, 0] * w[:, None] + NEIGHBOURS[None, :, 1]
    nb_flat = nb.reshape(-1)
    row9 = np.arange(n, dtype=np.int64) * 9
    cur = si * w + sj  # flat cell index within each agent's grid
    visited = np.empty((max_steps + 1, n), np.int64)
    visited[0] = cur
    dirs, doff = grids.dir_flat, grids.dir_off
    stopped_at = np.full(n, max_steps, np.int64)
    steps = 0
    for step in range(1, max_steps + 1):
        code = dirs[doff + cur]
        stop = code == STOP
        if stop.any():
            newly = stop & (stopped_at == max_steps)
            stopped_at[newly] = step - 1
            if (stopped_at < max_steps).all():
                break
        cur = cur + nb_flat[row9 + code]
        visited[step] = cur
        steps = step
    count = np.minimum(stopped_at, steps) + 1
    ci, cj = np.divmod(visited[: steps + 1].T, w[:, None])
    fin = np.isfinite(grids.field_flat[grids.field_off + si * w + sj])
    end_i, end_j = ci[np.arange(n), count - 1], cj[np.arange(n), count - 1]
    reached = fin & (np.abs(end_i - gi) <= 1) & (np.abs(end_j - gj) <= 1)
    s = int(count.max())
    rows = np.arange(n)
    pad = np.arange(s)[None, :] >= count[:, None]
    ci = np.where(pad, end_i[:, None], ci[:, :s])
    cj = np.where(pad, end_j[:, None], cj[:, :s])
    pts = grids.to_world(ci, cj)
    pts[:, 0] = start
    out = np.concatenate([pts, pts[:, -1:]], axis=1)
    hit_rows = np.nonzero(reached)[0]
    out[hit_rows, count[hit_rows]] = goal[hit_rows]
    count = count + reached
    pad = np.arange(s + 1)[None, :] >= count[:, None]
    out = np.where(pad[..., None], out[rows, count - 1][:, None, :], out)
    return Descent(out, count, reached)


def visible(grids: GridBatch, a: np.ndarray, b: np.ndarray, step_cells: float = 0.5,
            thresh: np.ndarray | None = None, bilinear: bool = False) -> np.ndarray:
    """(n, 2) world segment ends inside the grid -> (n,) bool: every sample (``step_cells``
    apart) has clearance > ``thresh`` (n,) [m] (default: the agent radius), read at the
    nearest cell (fast; the grid's own notion of free) or, with ``bilinear``, interpolated
    (sub-cell accurate: paths may graze the inflated boundary between cell centres).
    Segments between in-grid points never leave the grid."""
    ca = grids.to_grid(a).astype(np.float32)
    d = grids.to_grid(b).astype(np.float32) - ca
    length = np.hypot(d[:, 0], d[:, 1])
    if length.size == 0:
        return np.ones(0, bool)
    m = int(np.ceil(float(length.max()) / step_cells)) + 1
    t = np.minimum(np.arange(m, dtype=np.float32)[None, :] * (np.float32(step_cells) / np.maximum(length[:, None], 1e-6)),
                   np.float32(1.0))
    th = (grids.radius if thresh is None else thresh)[:, None].astype(np.float32)
    w = grids.width[:, None]
    if bilinear:
        x = ca[:, 0:1] + t * d[:, 0:1]
        y = ca[:, 1:2] + t * d[:, 1:2]
        j0 = np.minimum(x.astype(np.int64), w - 2)
        i0 = np.minimum(y.astype(np.int64), grids.height[:, None] - 2)
        fx, fy = x - j0, y - i0
        base = grids.clear_off[:, None] + i0 * w + j0
        f = grids.clear_flat
        c = (f[base] * (1 - fx) + f[base + 1] * fx) * (1 - fy) + (f[base + w] * (1 - fx) + f[base + w + 1] * fx) * fy
        return (c > th).all(axis=1)
    # coordinates are >= 0 inside the grid: floor(x + 0.5) rounds to the nearest cell
    col = (ca[:, 0:1] + 0.5 + t * d[:, 0:1]).astype(np.int64)
    row = (ca[:, 1:2] + 0.5 + t * d[:, 1:2]).astype(np.int64)
    row *= w
    row += col
    row += grids.clear_off[:, None]
    return (grids.clear_flat[row] > th).all(axis=1)


def tighten(grids: GridBatch, lines: Polylines, iters: int = 8, step_cells: float = 0.5,
            bilinear: bool = True) -> Polylines:
    """Shorten keypoint paths: every interior keypoint moves toward the chord of its two
    neighbours as far as both its segments stay visible (halving moves from the full chord
    distance down to 1/32), alternating odd and even keypoints; keypoints whose neighbours
    see each other are dropped. Removes the cell-centre quantisation of grid corners."""
    pts = lines.points.copy()
    count = lines.count.copy()
    n, p, _ = pts.shape
    for it in range(iters):
        for parity in (1, 2):
            kk = np.arange(parity, p - 1, 2)
            if kk.size == 0:
                continue
            rows, ks = np.nonzero(kk[None, :] < (count[:, None] - 1))
            if rows.size == 0:
                continue
            ks = kk[ks]
            a, c, b = pts[rows, ks - 1], pts[rows, ks], pts[rows, ks + 1]
            ab = b - a
            t = np.clip(((c - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
            target = a + t[:, None] * ab
            sub = grids.take(rows)
            done = np.zeros(rows.size, bool)
            for frac in (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125):
                todo = np.nonzero(~done)[0]
                if todo.size == 0:
                    break
                q = c[todo] + frac * (target[todo] - c[todo])
                s2 = sub.take(todo)
                ok = visible(s2, a[todo], q, step_cells, bilinear=bilinear)
                ok[ok] &= visible(s2.take(np.nonzero(ok)[0]), q[ok], b[todo][ok], step_cells, bilinear=bilinear)
                c[todo[ok]] = q[ok]
                done[todo[ok]] = True
            pts[rows, ks] = c
        pts, count = _drop_collinear(pts, count)
    return Polylines(pts, count)


def _drop_collinear(pts: np.ndarray, count: np.ndarray, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Remove interior vertices lying on the chord of their neighbours; re-pad."""
    n, p, _ = pts.shape
    if p < 3:
        return pts, count
    a, c, b = pts[:, :-2], pts[:, 1:-1], pts[:, 2:]
    ab = b - a
    cross = np.abs(ab[..., 0] * (c - a)[..., 1] - ab[..., 1] * (c - a)[..., 0]) / np.maximum(np.hypot(*ab.transpose(2, 0, 1)), 1e-12)
    k = np.arange(1, p - 1)[None, :]
    drop = np.zeros((n, p), bool)
    drop[:, 1:-1] = (cross < tol) & (k < count[:, None] - 1)
    if not drop.any():
        return pts, count
    keep = ~drop & (np.arange(p)[None, :] < count[:, None])
    order = np.argsort(~keep, axis=1, kind="stable")
    new = np.take_along_axis(pts, order[..., None], axis=1)
    count = keep.sum(1)
    pad = np.arange(p)[None, :] >= count[:, None]
    new = np.where(pad[..., None], new[np.arange(n), count - 1][:, None, :], new)
    return new, count


def string_pull(grids: GridBatch, path: Descent, max_keypoints: int = 64, step_cells: float = 0.5,
                margin: float = 0.0, bilinear: bool = False) -> Polylines:
    """Keypoints of each descent path by greedy farthest line of sight.

    Returns :class:`Polylines` whose first point is the path's start and last its end.
    Segments between consecutive keypoints were checked free (samples ``step_cells`` apart).
    ``margin`` [m] > 0 keeps shortcuts as far from obstacles as the descent path they replace
    was (up to ``margin`` beyond the radius): for clearance-aware costs, whose descent keeps
    away from obstacles on purpose; 0 gives the pure shortest path.
    """
    n, s, _ = path.points.shape
    pts = path.points
    last = path.count - 1
    anchor = np.zeros(n, np.int64)
    kp = [pts[:, 0]]
    kcount = np.ones(n, np.int64)
    rows_all = np.arange(n)
    if margin > 0:
        pi, pj, _ = grids.cell(pts)
        cpath = grids.gather(grids.clear_flat, grids.clear_off, pi, pj).astype(np.float64)
        tol = 0.25 * grids.res
    for _ in range(max_keypoints):
        act = np.nonzero(anchor < last)[0]
        if act.size == 0:
            break
        sub = grids.take(act)
        if margin > 0:  # per-target thresholds: radius + min(margin, least path clearance since anchor)
            cp = np.where(np.arange(s)[None, :] >= anchor[act, None], cpath[act], np.inf)
            run = np.minimum.accumulate(cp, axis=1) - sub.radius[:, None]
            th_all = sub.radius[:, None] + np.maximum(np.minimum(margin, run) - tol[act, None], 0.0)
        a_pts = pts[act, anchor[act]]
        lo = anchor[act] + 1
        hi = last[act].copy()
        th = th_all[np.arange(act.size), hi] if margin > 0 else None
        vis_end = visible(sub, a_pts, pts[act, hi], step_cells, th, bilinear)
        lo = np.where(vis_end, hi, lo)
        while True:
            open_ = np.nonzero(hi - lo > 1)[0]
            if open_.size == 0:
                break
            mid = (lo[open_] + hi[open_]) // 2
            th = th_all[open_, mid] if margin > 0 else None
            v = visible(sub.take(open_), a_pts[open_], pts[act[open_], mid], step_cells, th, bilinear)
            lo[open_] = np.where(v, mid, lo[open_])
            hi[open_] = np.where(v, hi[open_], mid)
        new = anchor.copy()
        new[act] = lo
        kp.append(pts[rows_all, new])
        kcount[act] += 1
        anchor = new
    out = np.stack(kp, axis=1)
    pad = np.arange(out.shape[1])[None, :] >= kcount[:, None]
    out = np.where(pad[..., None], out[rows_all, kcount - 1][:, None, :], out)
    return Polylines(out, kcount)


def polyline_lengths(lines: Polylines) -> np.ndarray:
    """(N,) float64 total length [m] of each polyline (padding adds nothing)."""
    d = np.diff(lines.points, axis=1)
    return np.hypot(d[..., 0], d[..., 1]).sum(axis=1)


def sample_polyline(points: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and headings along padded polylines at arc lengths.

    points: (N, P, 2) [m] (padding repeats the last point); s: (N, M) arc lengths [m]
    (clipped to each length). Returns (N, M, 2) xy and (N, M) heading [rad] of the
    segment under each sample (the last non-degenerate segment beyond the end).
    """
    n, p, _ = points.shape
    d = np.diff(points, axis=1)
    seg = np.hypot(d[..., 0], d[..., 1])
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seg, axis=1)], axis=1)
    total = cum[:, -1:]
    s = np.clip(s, 0.0, total)
    if p < 2:
        return np.repeat(points[:, :1], s.shape[1], axis=1), np.zeros(s.shape)
    # segment index of each sample: one searchsorted over all rows made increasing by offsets
    big = float(total.max()) + 1.0
    rows = np.arange(n)[:, None]
    flat = (cum[:, 1:] + rows * big).reshape(-1)
    k = np.searchsorted(flat, (s + rows * big).reshape(-1), side="left").reshape(s.shape) - rows * (p - 1)
    k = np.clip(k, 0, p - 2)
    seg_len = seg[rows, k]
    t = np.where(seg_len > 1e-12, (s - cum[rows, k]) / np.maximum(seg_len, 1e-12), 0.0)
    xy = points[rows, k] + t[..., None] * d[rows, k]
    heading = _segment_headings(d, seg)
    return xy, heading[rows, k]


def _segment_headings(d: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(N, P-1) heading of each segment; degenerate segments inherit the previous one."""
    ang = np.arctan2(d[..., 1], d[..., 0])
    valid = seg > 1e-9
    n, m = seg.shape
    idx = np.where(valid, np.arange(m)[None, :], -1)
    idx = np.maximum.accumulate(idx, axis=1)
    first = np.argmax(valid, axis=1)  # leading degenerate segments take the first valid heading
    idx = np.where(idx < 0, first[:, None], idx)
    return ang[np.arange(n)[:, None], idx]


def geodesic_distance(wmap: WalkableMap, start: np.ndarray, goal: np.ndarray,
                      cfg: GoalFieldConfig = GoalFieldConfig()) -> float:
    """Shortest-path length [m] from ``start`` (2,) to ``goal`` (2,) over ``wmap.free``; inf if
    unreachable. The length of the string-pulled path on the geodesic field (more accurate
    than the fast-marching value itself, which runs ~1 % long around corners)."""
    field = GoalField.compute(wmap, goal, "geodesic", cfg)
    s = np.asarray(start, np.float64).reshape(1, 2)
    if not np.isfinite(s).all():
        raise InputError(f"{wmap.name}: start {s[0].tolist()} is not a finite world (x, y) [m]")
    d = float(field.distance_at(s)[0])
    if not np.isfinite(d) or not wmap.is_free(s)[0]:
        return d
    lines, reached = raw_paths(wmap, field, s, max_length=2.0 * d + 1.0)
    return float(polyline_lengths(lines)[0]) if reached[0] else d
