"""nav.grid_lookup: the one set of grid lookups (nearest cell, bilinear, finite bilinear, packed grids)."""

import numpy as np

from navol.nav.grid_lookup import (bilinear, bilinear_cell, bilinear_finite, flat_bilinear, flat_bilinear_finite,
                                   lerp_finite, nearest_cell)

GRID = np.arange(12, dtype=np.float32).reshape(3, 4)  # value = 4 * row + col


def test_bilinear_is_exact_on_a_linear_grid_and_outside_the_centre_hull_gets_the_fill():
    cr = np.array([[0.0, 0.0], [3.0, 2.0], [1.25, 0.5], [2.999, 1.999], [-0.01, 1.0], [3.01, 1.0]])
    out = bilinear(GRID, cr, outside=-7.0)
    np.testing.assert_allclose(out[:4], 4 * cr[:4, 1] + cr[:4, 0], atol=1e-5)  # the far edge: clipped 1e-6 inside
    assert out[4] == -7.0 and out[5] == -7.0
    inside, i0, j0, fc, fr = bilinear_cell(cr[:, 0], cr[:, 1], 3, 4)
    assert inside.tolist() == [True, True, True, True, False, False]
    assert (j0 + 1 <= 3).all() and (i0 + 1 <= 2).all()  # the +1 corner stays on the grid


def test_nearest_cell_reaches_half_a_cell_beyond_the_outer_centres():
    i, j, inside = nearest_cell(np.array([[-0.49, 0.0], [-0.51, 0.0], [3.49, 2.49], [3.51, 2.0]]), 3, 4)
    assert inside.tolist() == [True, False, True, False]
    assert j.tolist() == [0, 0, 3, 3] and i.tolist() == [0, 0, 2, 2]  # clipped onto the grid


def test_finite_bilinear_renormalises_over_finite_corners_and_falls_back_to_the_nearest_finite():
    g = np.array([[1.0, np.inf], [3.0, np.inf]])
    out = bilinear_finite(g, np.array([[0.5, 0.5], [1.0, 0.0], [0.0, 1.0], [-0.1, 0.0]]))
    assert out[0] == 2.0  # the two finite corners, renormalised
    assert out[1] == 1.0  # on an unreachable corner: only the finite ones count
    assert abs(out[2] - 3.0) < 1e-5 and np.isinf(out[3])
    lone = np.array([[4.0, np.inf], [np.inf, np.inf]])
    assert bilinear_finite(lone, np.array([[1.0, 1.0]]))[0] == 4.0  # weight ~1e-12: the nearest finite corner
    assert np.isinf(bilinear_finite(np.full((2, 2), np.inf), np.array([[0.5, 0.5]])))[0]
    vals = np.array([[np.inf, np.inf, np.inf, np.inf]])
    assert np.isinf(lerp_finite(vals, np.array([0.3]), np.array([0.3]), np.array([True])))[0]


def test_packed_lookups_equal_the_per_grid_ones():
    rng = np.random.default_rng(0)
    grids = [rng.uniform(0, 5, (3, 4)), rng.uniform(0, 5, (5, 2))]
    unreachable = [grids[0], grids[1].copy()]
    unreachable[1][1, 0] = np.inf
    off = np.array([0, 12])
    h, w = np.array([3, 5]), np.array([4, 2])
    cr = rng.uniform(-0.5, 4.5, (200, 2))
    k = rng.integers(0, 2, 200)
    for fn_flat, fn_one, gs in ((flat_bilinear, lambda g, c: bilinear(g, c, 0.0), grids),
                                (flat_bilinear_finite, bilinear_finite, unreachable)):
        flat = np.concatenate([g.ravel() for g in gs] + [np.zeros(8)])
        got = fn_flat(flat, off[k], h[k], w[k], cr[:, 0], cr[:, 1])
        want = np.array([fn_one(gs[e], cr[n:n + 1])[0] for n, e in enumerate(k)])
        np.testing.assert_array_equal(got, want)
