"""Grid lookups: where a point falls on a 2D grid and the value there (nearest cell or bilinear).

Every lookup of NavOL's grids goes through here: :class:`~navol.nav.walkable.WalkableMap`
(one grid), :class:`~navol.nav.grid_batch.GridBatch` (N agents' grids packed in one flat
buffer), :class:`~navol.nav.goal_field.GoalField` and the simulator's
:class:`~navol.sim.robot.MapCollider`.

Grid convention (see :mod:`navol.nav.walkable`): arrays are indexed ``[row i, col j]``,
continuous grid coords are ``(col c, row r)`` with cell centres at whole numbers. Edge
rules, the same for every grid:

* **nearest cell** (``np.rint``): inside when the rounded cell lies on the grid (so up to
  half a cell beyond the outer centres); indices are clipped onto the grid.
* **bilinear**: inside when the point lies within the hull of the cell centres
  (``0 <= c <= w - 1``, ``0 <= r <= h - 1``); points outside get the caller's ``outside``
  value (``0`` for clearance). The *finite* variant (cost-to-go fields, where unreachable
  cells are ``inf``) renormalises the weights over the finite corners, takes the nearest
  finite corner where those weights vanish, and is ``inf`` outside or with no finite corner.

``h`` and ``w`` may be arrays broadcastable to the coordinates (batched grids of different sizes).
"""

from __future__ import annotations

import numpy as np

__all__ = ["nearest_cell", "bilinear_cell", "lerp", "lerp_finite", "bilinear", "bilinear_finite",
           "flat_bilinear", "flat_bilinear_finite"]


def nearest_cell(cr: np.ndarray, h, w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest cells of continuous grid coords ``cr`` (..., 2) (col, row): rows ``i``, cols ``j``
    (int64, clipped onto the grid) and the in-map mask (...,) bool."""
    cr = np.rint(cr)
    inside = (cr[..., 0] >= 0) & (cr[..., 0] < w) & (cr[..., 1] >= 0) & (cr[..., 1] < h)
    j = np.clip(cr[..., 0], 0, w - 1).astype(np.int64)
    i = np.clip(cr[..., 1], 0, h - 1).astype(np.int64)
    return i, j, inside


def bilinear_cell(c: np.ndarray, r: np.ndarray, h, w):
    """Locate grid coords (col ``c``, row ``r``) for a bilinear lookup on an (h, w) grid.

    Returns ``inside`` (within the cell-centre hull), the lower-left cell ``i0, j0``
    (int64, clipped so ``+1`` stays on the grid) and the fractions ``fc, fr`` in [0, 1).
    """
    inside = (c >= 0) & (c <= w - 1) & (r >= 0) & (r <= h - 1)
    c = np.clip(c, 0, w - 1.000001)
    r = np.clip(r, 0, h - 1.000001)
    j0 = np.floor(c).astype(np.int64)
    i0 = np.floor(r).astype(np.int64)
    return inside, i0, j0, c - j0, r - i0


def lerp(v00, v01, v10, v11, fc, fr):
    """Bilinear blend of the corner values (row 0 / 1, col 0 / 1) at fractions ``fc`` (col), ``fr`` (row)."""
    return (v00 * (1 - fc) + v01 * fc) * (1 - fr) + (v10 * (1 - fc) + v11 * fc) * fr


def lerp_finite(vals: np.ndarray, fc: np.ndarray, fr: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Bilinear blend over the finite ones of (N, 4) corner values (00, 01, 10, 11) -> (N,) float64.

    Weights are renormalised over finite corners; where they vanish (a point on an
    unreachable corner) the nearest finite corner's value; ``inf`` outside or with none finite.
    """
    vals = vals.astype(np.float64)
    wts = np.stack([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr], 1)
    fin = np.isfinite(vals)
    wts = np.where(fin, wts, 0.0)
    tot = wts.sum(1)
    num = (np.where(fin, vals, 0.0) * wts).sum(1)
    out = np.where(fin, vals, np.inf).min(1)  # nearest finite corner when weights vanish
    good = tot > 1e-9
    out[good] = num[good] / tot[good]
    out[~inside] = np.inf
    return out


def bilinear(grid: np.ndarray, cr: np.ndarray, outside: float = 0.0) -> np.ndarray:
    """Bilinear interpolation of ``grid`` (H, W) at grid coords ``cr`` (..., 2) (col, row).

    Points outside the cell-centre hull get ``outside``. Returns float64 (...).
    """
    h, w = grid.shape
    inside, i0, j0, fc, fr = bilinear_cell(cr[..., 0], cr[..., 1], h, w)
    g = grid
    return np.where(inside, lerp(g[i0, j0], g[i0, j0 + 1], g[i0 + 1, j0], g[i0 + 1, j0 + 1], fc, fr), outside)


def bilinear_finite(grid: np.ndarray, cr: np.ndarray) -> np.ndarray:
    """:func:`lerp_finite` lookup of ``grid`` (H, W) at (N, 2) grid coords (col, row) -> (N,) float64."""
    h, w = grid.shape
    inside, i0, j0, fc, fr = bilinear_cell(cr[:, 0], cr[:, 1], h, w)
    vals = np.stack([grid[i0, j0], grid[i0, j0 + 1], grid[i0 + 1, j0], grid[i0 + 1, j0 + 1]], 1)
    return lerp_finite(vals, fc, fr, inside)


def flat_bilinear(flat: np.ndarray, off, h, w, c: np.ndarray, r: np.ndarray, outside: float = 0.0) -> np.ndarray:
    """Bilinear lookup in grids packed row-major in one flat buffer (grid ``k`` at ``flat[off[k]:]``).

    off, h, w: offsets and shapes broadcastable to the coords ``c`` (col), ``r`` (row).
    Points outside their grid's cell-centre hull get ``outside``. Returns float64.
    """
    inside, i0, j0, fc, fr = bilinear_cell(c, r, h, w)
    base = off + i0 * w + j0
    f = flat
    return np.where(inside, lerp(f[base], f[base + 1], f[base + w], f[base + w + 1], fc, fr), outside)


def flat_bilinear_finite(flat: np.ndarray, off, h, w, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """:func:`lerp_finite` lookup in packed grids (as :func:`flat_bilinear`) at (N,) coords -> (N,) float64."""
    inside, i0, j0, fc, fr = bilinear_cell(c, r, h, w)
    base = off + i0 * w + j0
    return lerp_finite(flat[np.stack([base, base + 1, base + w, base + w + 1], 1)], fc, fr, inside)
