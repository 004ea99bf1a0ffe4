"""Post-processing of raw keypoint paths, as the NavOL paper describes it.

Steps, each switchable (all off = the "w/o path processing" ablation):

1. **line search**: every interior keypoint moves up to ``line_search_max`` (0.1 m)
   along the clearance gradient (away from the nearest obstacle), to the sampled
   offset of largest clearance;
2. **resampling**: uniform arc-length resampling at ``resample_spacing`` (0.25 m);
3. **spline**: a 2D cubic spline (scipy) through the resampled points, evaluated
   densely (its tangent gives the waypoint headings);
4. **projection**: output points that are not on free space ascend the clearance
   until they are (at most ``projection_max``).

:func:`process_paths` returns the output waypoints sampled every ``spacing`` metres
of arc length, with headings, batched over N agents.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from navol.config import check_range
from navol.nav.grid_batch import GridBatch
from navol.nav.path import Polylines, sample_polyline, snap_to_free

__all__ = ["PostprocessConfig", "RAW", "line_search", "resample", "spline_dense", "process_paths"]


@dataclass(frozen=True)
class PostprocessConfig:
    """Switches and parameters of path post-processing."""

    line_search: bool = True  # move interior keypoints away from the nearest obstacle
    line_search_max: float = 0.1  # largest keypoint move of the line search [m]
    line_search_steps: int = 5  # offsets tried in (0, line_search_max]
    resample: bool = True  # uniform arc-length resampling of the path
    resample_spacing: float = 0.25  # resampling spacing [m]
    spline: bool = True  # 2D cubic spline through the resampled points
    spline_density: int = 8  # spline evaluations per resampled interval
    project: bool = True  # project output points back onto free space
    projection_max: float = 0.3  # largest projection move [m]

    def __post_init__(self) -> None:
        check_range(self, "line_search_max", 0.0)
        check_range(self, "line_search_steps", 1, 100)
        check_range(self, "resample_spacing", 0.0, lo_open=True)
        check_range(self, "spline_density", 1, 64)
        check_range(self, "projection_max", 0.0)


#: No post-processing at all (the paper's "w/o path processing" ablation).
RAW = PostprocessConfig(line_search=False, resample=False, spline=False, project=False)


def line_search(grids: GridBatch, lines: Polylines, max_move: float, steps: int) -> Polylines:
    """Move interior keypoints along the clearance gradient to the best of ``steps`` offsets."""
    p = lines.points.copy()
    n, k, _ = p.shape
    interior = (np.arange(k)[None, :] > 0) & (np.arange(k)[None, :] < lines.count[:, None] - 1)
    if not interior.any():
        return Polylines(p, lines.count)
    u = grids.clearance_gradient(p)  # (N, K, 2)
    t = np.linspace(0.0, max_move, steps + 1)  # (T,)
    cand = p[:, :, None, :] + t[None, None, :, None] * u[:, :, None, :]  # (N, K, T, 2)
    c = grids.clearance_at(cand.reshape(n, -1, 2)).reshape(n, k, -1)
    c = np.where(grids.free_at(cand.reshape(n, -1, 2)).reshape(n, k, -1), c, -np.inf)
    best = np.argmax(c, axis=2)
    moved = np.take_along_axis(cand, best[:, :, None, None], axis=2)[:, :, 0]
    p = np.where(interior[..., None], moved, p)
    last = p[np.arange(n), lines.count - 1]
    pad = np.arange(k)[None, :] >= lines.count[:, None]
    p = np.where(pad[..., None], last[:, None, :], p)
    return Polylines(p, lines.count)


def resample(lines: Polylines, spacing: float) -> Polylines:
    """Uniform arc-length resampling every ``spacing`` [m], keeping both ends exactly."""
    d = np.diff(lines.points, axis=1)
    total = np.hypot(d[..., 0], d[..., 1]).sum(axis=1)
    m = np.ceil(total / spacing - 1e-9).astype(np.int64)  # intervals
    count = np.maximum(m, 0) + 1
    s = np.arange(int(count.max()))[None, :] * spacing
    s = np.minimum(s, total[:, None])
    xy, _ = sample_polyline(lines.points, s)
    return Polylines(xy, np.where(total > 1e-9, count, 1))


@functools.lru_cache(maxsize=256)
def _spline_matrix(count: int, density: int) -> np.ndarray:
    """(D, count) linear map from ``count`` control points to the natural cubic spline through
    them (index-parameterised, scipy CubicSpline) evaluated ``density`` times per interval."""
    from scipy.interpolate import CubicSpline

    u = np.linspace(0.0, count - 1, (count - 1) * density + 1)
    m = CubicSpline(np.arange(count), np.eye(count), axis=0, bc_type="natural")(u)
    m.setflags(write=False)
    return m


def spline_dense(lines: Polylines, density: int) -> Polylines:
    """Cubic spline (natural ends) through each polyline's points (index-parameterised),
    evaluated ``density`` times per interval. Lines with < 3 points are kept as they are.
    A spline is linear in its control points, so each point count is one cached matrix."""
    n = lines.points.shape[0]
    cmax = int(lines.count.max())
    out = np.empty((n, max((cmax - 1) * density + 1, 1), 2))
    count = np.empty(n, np.int64)
    for c in np.unique(lines.count):
        rows = np.nonzero(lines.count == c)[0]
        pts = lines.points[rows, :c]
        if c < 3:
            dense = pts
        else:
            mat = _spline_matrix(int(c), density)  # (D, c) @ (c, n*2) as one BLAS product
            dense = (mat @ pts.transpose(1, 0, 2).reshape(c, -1)).reshape(-1, rows.size, 2).transpose(1, 0, 2)
        out[rows, : dense.shape[1]] = dense
        out[rows, dense.shape[1]:] = dense[:, -1:]
        count[rows] = dense.shape[1]
    return Polylines(out, count)


def process_paths(grids: GridBatch, raw: Polylines, spacing: float, num: int,
                  cfg: PostprocessConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Post-process N raw keypoint paths and sample ``num`` outputs every ``spacing`` metres.

    Output point k (1-based) lies at arc length ``k * spacing`` from the start; beyond the
    path's end it is the end point (padding). Returns xy (N, num, 2) float64 world [m],
    heading (N, num) float64 world [rad] (path tangent; the last heading when padded) and
    ok (N,) bool: every output point lies on free space.
    """
    lines = raw
    if cfg.line_search and cfg.line_search_max > 0:
        lines = line_search(grids, lines, cfg.line_search_max, cfg.line_search_steps)
    if cfg.resample:
        lines = resample(lines, cfg.resample_spacing)
    if cfg.spline:
        lines = spline_dense(lines, cfg.spline_density)
    s = np.arange(1, num + 1)[None, :] * spacing
    s = np.broadcast_to(s, (raw.points.shape[0], num))
    xy, heading = sample_polyline(lines.points, s)
    n = xy.shape[0]
    if cfg.project:
        flat, ok = snap_to_free(grids.take(np.repeat(np.arange(n), num)), xy.reshape(-1, 2), cfg.projection_max)
        xy = flat.reshape(n, num, 2)
    free = grids.take(np.arange(n)).free_at(xy)
    if not free.all():
        # fall back to the raw path where a point could not be made free
        raw_xy, raw_heading = sample_polyline(raw.points, s)
        xy = np.where(free[..., None], xy, raw_xy)
        heading = np.where(free, heading, raw_heading)
        free = grids.free_at(xy)
    return xy, heading, free.all(axis=1)
