"""Metrics against hand-computed episodes."""

from __future__ import annotations

import numpy as np
import pytest

from navol.bench import metrics as M
from navol.errors import InputError


def test_success_exactly_at_radius_and_just_outside():
    goal = np.array([[0.0, 0.0]] * 4)
    final = np.array([[1.0, 0.0], [0.6, 0.8], [1.0 + 1e-9, 0.0], [0.0, 1.4]])
    s = M.is_success(final, goal, final_speed=0.0)
    assert s.tolist() == [True, True, False, False]
    # NavDP's code radius accepts the last one
    assert M.is_success(final, goal, 0.0, radius=M.NAVDP_SUCCESS_RADIUS).tolist() == [True] * 4


def test_success_needs_stop_and_ignores_z():
    final = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    goal = np.array([[0.5, 0.0, 0.0]] * 3)
    s = M.is_success(final, goal, final_speed=np.array([0.0, 0.5, 0.49]))
    assert s.tolist() == [True, False, True]


def test_collision_that_leaves_robot_stuck_is_failure():
    # The robot drives 2 m towards a goal 5 m away, hits a wall and stays there (speed 0).
    traj = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]] + [[2.0, 0.0]] * 30)
    goal = np.array([[5.0, 0.0]])
    s = M.is_success(traj[-1:], goal, 0.0, stuck=True)
    assert not s[0]
    assert M.spl(s, np.array([5.0]), np.array([M.path_length(traj)]))[0] == 0.0
    # stuck is a failure even within the radius (the paper's rule)
    assert not M.is_success(np.array([[4.5, 0.0]]), goal, 0.0, stuck=True)[0]


def test_path_length_hand_computed():
    xy = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [3.0, 4.0, 2.0], [3.0, 0.0, 0.0]])
    assert M.path_length(xy) == pytest.approx(9.0)
    assert M.path_length(np.zeros((1, 2))) == 0.0
    with pytest.raises(InputError):
        M.path_length(np.zeros(3))


def test_spl_with_detour_geodesic_vs_euclidean():
    # Start (0,0), goal (4,0), a wall between: geodesic L = 6 m (around), agent travelled P = 8 m.
    s = np.array([True, True, False])
    L = np.array([6.0, 6.0, 6.0])
    P = np.array([8.0, 5.0, 8.0])  # second: P < L (cut inside the success radius) -> ratio 1
    out = M.spl(s, L, P)
    np.testing.assert_allclose(out, [0.75, 1.0, 0.0])
    start = np.zeros((3, 2))
    goal = np.array([[4.0, 0.0]] * 3)
    np.testing.assert_allclose(M.euclidean_spl(s, start, goal, P), [0.5, 0.8, 0.0])


def test_spl_rejects_unreachable_and_shape_mismatch():
    with pytest.raises(InputError, match="unreachable"):
        M.spl(np.array([True]), np.array([np.inf]), np.array([1.0]))
    with pytest.raises(InputError, match="shapes"):
        M.spl(np.array([True, False]), np.array([1.0]), np.array([1.0]))
    assert M.spl(np.array([True]), np.array([0.0]), np.array([0.0]))[0] == 1.0


def test_bootstrap_contains_mean_and_is_deterministic():
    rng = np.random.default_rng(3)
    v = (rng.random(100) < 0.6).astype(float)
    e1 = M.bootstrap_mean(v, seed=7)
    e2 = M.bootstrap_mean(v, seed=7)
    e3 = M.bootstrap_mean(v, seed=8)
    assert e1 == e2
    assert e1.lo <= e3.mean <= e1.hi
    # a continuous metric (SPL-like) shows that the seed drives the resampling
    w = rng.random(100)
    assert M.bootstrap_mean(w, seed=7) == M.bootstrap_mean(w, seed=7)
    assert M.bootstrap_mean(w, seed=7).lo != M.bootstrap_mean(w, seed=8).lo
    assert e1.mean == pytest.approx(v.mean())
    assert e1.lo <= e1.mean <= e1.hi
    # binomial standard error ~ 0.049: the 95 % interval is about +-0.1 wide
    assert 0.06 < e1.hi - e1.mean < 0.14 and 0.06 < e1.mean - e1.lo < 0.14


def test_bootstrap_constant_values_degenerate_interval():
    e = M.bootstrap_mean(np.ones(10))
    assert (e.mean, e.lo, e.hi) == (1.0, 1.0, 1.0)


def test_aggregate_mean_of_scene_means():
    scenes = ["a"] * 4 + ["b"] * 2
    succ = np.array([1, 1, 1, 1, 0, 0], float)
    out = M.aggregate(scenes, {"success": succ}, seed=1)
    assert out["a"]["success"].mean == 1.0 and out["b"]["success"].mean == 0.0
    assert out[M.OVERALL]["success"].mean == pytest.approx(0.5)  # not 4/6
    # stratified: every resample keeps one all-success and one all-failure scene
    assert out[M.OVERALL]["success"].lo == out[M.OVERALL]["success"].hi == 0.5
    # order of input does not change the result
    perm = [5, 0, 4, 1, 2, 3]
    out2 = M.aggregate([scenes[i] for i in perm], {"success": succ[perm]}, seed=1)
    assert out2[M.OVERALL]["success"] == out[M.OVERALL]["success"]


def test_paired_difference_matches_by_key_and_rejects_mismatch():
    keys_a = [("s", str(i)) for i in range(50)]
    a = np.zeros(50)
    b = np.zeros(50)
    b[:10] = 1.0  # B succeeds on 10 more episodes
    keys_b = keys_a[::-1]
    d = M.paired_difference(keys_a, a, keys_b, b[::-1], seed=0)
    assert d.mean == pytest.approx(0.2)
    assert d.lo > 0.05 and d.hi < 0.35 and d.lo <= d.mean <= d.hi
    assert d == M.paired_difference(keys_a, a, keys_b, b[::-1], seed=0)
    with pytest.raises(InputError, match="only in A"):
        M.paired_difference(keys_a, a, keys_a[:-1], b[:-1])
    with pytest.raises(InputError, match="twice"):
        M.paired_difference(keys_a + keys_a[:1], np.zeros(51), keys_a, b)


def test_paired_is_tighter_than_unpaired_when_agents_agree():
    # Two agents sharing most outcomes: the paired CI of the difference is much
    # narrower than what two independent intervals would suggest.
    rng = np.random.default_rng(0)
    a = (rng.random(200) < 0.5).astype(float)
    b = a.copy()
    flip = rng.choice(200, 8, replace=False)
    b[flip] = 1.0
    keys = [("x", str(i)) for i in range(200)]
    d = M.paired_difference(keys, a, keys, b)
    ea, eb = M.bootstrap_mean(a), M.bootstrap_mean(b)
    assert (d.hi - d.lo) < 0.5 * ((ea.hi - ea.lo) + (eb.hi - eb.lo)) / 2


def test_euclidean_spl_never_exceeds_geodesic_spl():
    rng = np.random.default_rng(1)
    start, goal = rng.uniform(0, 10, (50, 2)), rng.uniform(0, 10, (50, 2))
    euclid = M.planar_distance(start, goal)
    L = euclid * rng.uniform(1.0, 2.0, 50)  # geodesic >= straight line
    P = L * rng.uniform(0.9, 1.5, 50)
    s = rng.random(50) < 0.7
    assert (M.euclidean_spl(s, start, goal, P) <= M.spl(s, L, P) + 1e-12).all()
