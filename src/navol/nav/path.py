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

from navol.nav.grid_batch import NEIGHBOUR_LEN, NEIGHBOURS, GridBatch

__all__ = ["Descent", "Polylines", "single_batch", "raw_paths", "snap_to_free", "descend", "string_pull", "polyline_lengths",
           "sample_polyline"]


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


def single_batch(wmap, field_values: np.ndarray, n: int) -> GridBatch:
    """A :class:`GridBatch` of ``n`` agents sharing one map and one field (no bank needed)."""
    h, w = wmap.shape
    z = np.zeros(n, np.int64)
    return GridBatch(np.full(n, h, np.int64), np.full(n, w, np.int64), np.full(n, wmap.resolution),
                     np.tile(wmap.origin, (n, 1)), np.ascontiguousarray(field_values, np.float32).reshape(-1), z,
                     np.ascontiguousarray(wmap.clearance, np.float32).reshape(-1), z.copy(),
                     np.full(n, wmap.agent_radius))


def raw_paths(wmap, field, starts: np.ndarray, max_length: float, step_cells: float = 0.5,
              max_keypoints: int = 256) -> tuple[Polylines, np.ndarray]:
    """Full raw keypoint paths from (N, 2) free world starts to ``field``'s goal on ``wmap``.

    max_length: longest path to follow [m]. Returns the polylines and (N,) bool reached.
    """
    starts = np.asarray(starts, np.float64).reshape(-1, 2)
    n = starts.shape[0]
    grids = single_batch(wmap, field.values, n)
    goal = np.tile(field.goal, (n, 1))
    desc = descend(grids, starts, goal, int(np.ceil(1.5 * max_length / wmap.resolution)) + 4)
    return string_pull(grids, desc, max_keypoints, step_cells), desc.reached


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
    """Steepest 8-neighbour descent of every agent's goal field.

    start: (N, 2) world xy [m] on free space (see :func:`snap_to_free`); goal: (N, 2)
    world xy [m]; max_steps: cell steps per agent. Stops at the goal's cell
    neighbourhood (then the goal is appended), at the budget, or where no neighbour is
    lower (unreachable start: ``reached`` False, a single point). Finite field values only
    exist on free cells, which never touch the grid border, so moves never leave the grid.
    """
    n = start.shape[0]
    si, sj, _ = grids.cell(start)
    gi, gj, _ = grids.cell(goal)
    w = grids.width
    flat = grids.field_flat
    cur_idx = grids.field_off + si * w + sj  # flat index into the field bank
    nb = NEIGHBOURS[None, :, 0] * w[:, None] + NEIGHBOURS[None, :, 1]  # (N, 8) flat offsets
    inv_len = 1.0 / NEIGHBOUR_LEN
    visited = np.empty((n, max_steps + 1), np.int64)
    visited[:, 0] = cur_idx
    count = np.ones(n, np.int64)
    cur = flat[cur_idx].astype(np.float64)
    reached = (np.abs(si - gi) <= 1) & (np.abs(sj - gj) <= 1) & np.isfinite(cur)
    active = np.nonzero(~reached & np.isfinite(cur))[0]
    for step in range(1, max_steps + 1):
        if active.size == 0:
            break
        cand = cur_idx[active, None] + nb[active]
        vals = flat[cand]
        slope = (vals - cur[active, None]) * inv_len
        k = np.argmin(slope, axis=1)
        rows = np.arange(active.size)
        moving = slope[rows, k] < 0
        idx = active[moving]
        new_idx = cand[rows, k][moving]
        cur_idx[idx] = new_idx
        cur[idx] = vals[rows, k][moving]
        visited[idx, step] = new_idx
        count[idx] += 1
        ni, nj = np.divmod(new_idx - grids.field_off[idx], w[idx])
        hit = np.zeros(active.size, bool)
        hit[moving] = (np.abs(ni - gi[idx]) <= 1) & (np.abs(nj - gj[idx]) <= 1)
        reached[active[hit]] = True
        active = active[moving & ~hit]
    s = int(count.max())
    vis = visited[:, :s] - grids.field_off[:, None]
    rows = np.arange(n)
    pad = np.arange(s)[None, :] >= count[:, None]
    vis = np.where(pad, vis[rows, count - 1][:, None], vis)
    ci, cj = np.divmod(vis, w[:, None])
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
            thresh: np.ndarray | None = None) -> np.ndarray:
    """(n, 2) world segment ends inside the grid -> (n,) bool: every sample (``step_cells``
    apart, nearest cell) is free, i.e. has clearance > ``thresh`` (n,) [m] (default: the
    agent radius). Segments between in-grid points never leave the grid."""
    ca = grids.to_grid(a)
    cb = grids.to_grid(b)
    d = cb - ca
    length = np.hypot(d[:, 0], d[:, 1])
    if length.size == 0:
        return np.ones(0, bool)
    m = int(np.ceil(length.max() / step_cells)) + 1
    t = np.minimum(np.arange(m, dtype=np.float64)[None, :] * (step_cells / np.maximum(length[:, None], 1e-9)), 1.0)
    col = np.rint(ca[:, 0:1] + t * d[:, 0:1]).astype(np.int64)
    row = np.rint(ca[:, 1:2] + t * d[:, 1:2]).astype(np.int64)
    c = grids.clear_flat[grids.clear_off[:, None] + row * grids.width[:, None] + col]
    th = grids.radius if thresh is None else thresh
    return (c > th[:, None]).all(axis=1)


def string_pull(grids: GridBatch, path: Descent, max_keypoints: int = 64, step_cells: float = 0.5,
                margin: float = 0.0) -> Polylines:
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
        vis_end = visible(sub, a_pts, pts[act, hi], step_cells, th)
        lo = np.where(vis_end, hi, lo)
        while True:
            open_ = np.nonzero(hi - lo > 1)[0]
            if open_.size == 0:
                break
            mid = (lo[open_] + hi[open_]) // 2
            th = th_all[open_, mid] if margin > 0 else None
            v = visible(sub.take(open_), a_pts[open_], pts[act[open_], mid], step_cells, th)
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
    k = (cum[:, None, 1:] < s[..., None]).sum(-1)  # segment index of each sample
    k = np.minimum(k, p - 2) if p >= 2 else np.zeros_like(k)
    rows = np.arange(n)[:, None]
    if p < 2:
        return np.repeat(points[:, :1], s.shape[1], axis=1), np.zeros(s.shape)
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
