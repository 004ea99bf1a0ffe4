import numpy as np
import pytest

from navol.errors import PlanningError
from navol.nav.goal_field import GoalField, GoalFieldConfig
from navol.nav.path import geodesic_distance
from navol.nav.walkable import WalkableMap
from tests.conftest import make_room


def test_straight_distance_matches_euclidean(corridor_map):
    f = GoalField.compute(corridor_map, np.array([7.0, 0.8]))
    d = f.distance_at(np.array([[1.0, 0.8], [4.0, 0.8], [7.0, 0.8]]))
    np.testing.assert_allclose(d, [6.0, 3.0, 0.0], atol=0.04)  # bilinear cone at the goal
    assert f.values.dtype == np.float32 and f.reachable


def l_turn_exact(a, b, c=np.array([2.0, 2.0]), r=0.2):
    """Exact shortest path from a to b wrapping the inflated corner c (radius r) on the free side."""
    la, lb = np.linalg.norm(a - c), np.linalg.norm(b - c)
    inner = np.arccos(np.dot(a - c, b - c) / (la * lb))
    wrap = (2 * np.pi - inner) - np.arccos(r / la) - np.arccos(r / lb)
    return np.sqrt(la ** 2 - r ** 2) + np.sqrt(lb ** 2 - r ** 2) + r * wrap


def test_l_turn_geodesic_close_to_analytic(l_map):
    a, b = np.array([5.0, 1.0]), np.array([1.0, 5.0])
    exact = l_turn_exact(a, b)
    assert abs(exact - 6.5226) < 1e-3
    fmm = GoalField.compute(l_map, b).distance_at(a[None])[0]
    assert 1.0 <= fmm / exact < 1.02
    pulled = geodesic_distance(l_map, a, b)
    assert 0.999 <= pulled / exact < 1.01


def test_unreachable_is_inf(islands_map):
    f = GoalField.compute(islands_map, np.array([6.0, 4.0]))
    d = f.distance_at(np.array([[2.0, 4.0], [6.0, 2.0], [-5.0, 0.0]]))
    assert np.isinf(d[0]) and np.isfinite(d[1]) and np.isinf(d[2])


def test_goal_off_free_space_snaps_or_is_unreachable(l_map):
    f = GoalField.compute(l_map, np.array([1.0, 2.1]), cfg=GoalFieldConfig(goal_snap=0.3))
    assert f.reachable and l_map.is_free(f.goal[None])[0]
    assert np.allclose(f.requested_goal, [1.0, 2.1])
    far = GoalField.compute(l_map, np.array([4.0, 4.0]))  # inside the block
    assert not far.reachable and np.isinf(far.values).all()


def test_clearance_cost_is_travel_time_and_prefers_clearance(corridor_map):
    geo = GoalField.compute(corridor_map, np.array([7.0, 0.8]), "geodesic")
    tt = GoalField.compute(corridor_map, np.array([7.0, 0.8]), "clearance")
    p = np.array([[1.0, 0.8], [1.0, 0.35]])
    dg, dt = geo.distance_at(p), tt.distance_at(p)
    assert tt.cost == "clearance"
    assert (dt >= dg - 1e-6).all()  # speed <= 1
    assert dt[1] - dt[0] > dg[1] - dg[0]  # near the wall is slower
    with pytest.raises(PlanningError, match="unknown goal-field cost"):
        GoalField.compute(corridor_map, np.array([7.0, 0.8]), "euclid")


def test_descent_codes_match_brute_force(u_map):
    from navol.nav.grid_batch import STOP
    from navol.nav.grid_batch import NEIGHBOUR_LEN, NEIGHBOURS

    f = GoalField.compute(u_map, np.array([1.0, 4.5]))
    codes = f.descent_dirs
    v = f.values
    rng = np.random.default_rng(0)
    h, w = v.shape
    for i, j in zip(rng.integers(1, h - 1, 300), rng.integers(1, w - 1, 300)):
        slopes = [(v[i + di, j + dj] - v[i, j]) / ln if np.isfinite(v[i + di, j + dj]) and np.isfinite(v[i, j])
                  else np.inf for (di, dj), ln in zip(NEIGHBOURS, NEIGHBOUR_LEN)]
        k = int(np.argmin(slopes))
        assert codes[i, j] == (k if slopes[k] < 0 else STOP)
    assert codes.dtype == np.uint8 and (codes[~np.isfinite(v)] == STOP).all()
    gi, gj, _ = u_map.cell_of(f.goal)
    assert codes[gi, gj] == STOP


@pytest.mark.parametrize("cost", ["geodesic", "clearance"])
def test_island_inside_the_initial_front_has_a_field_not_an_skfmm_error(cost):
    # a corner pocket whose free space is 2 x 2 cells: a goal at its middle is within one cell of
    # every cell, so the fast-marching front has no zero level set (skfmm: "no zero contour")
    p = 0.6
    room = make_room(size=3.0, boxes=[((0.1 + p, 0.1, 0), (2.9, 2.9, 1.0)), ((0.1, 0.1 + p, 0), (0.1 + p, 2.9, 1.0))])
    wmap = WalkableMap.build(room, 0, 0.25, 0.8)
    i, j = np.nonzero(wmap.free)
    assert len(i) == 4
    goal = wmap.grid_to_world(np.array([j.mean(), i.mean()]))
    field = GoalField.compute(wmap, goal, cost)
    vals = field.values[i, j]
    assert field.reachable and np.isfinite(vals).all() and (vals > 0).all()
    d = np.hypot(*(wmap.grid_to_world(np.stack([j, i], 1)) - goal).T)
    if cost == "geodesic":
        np.testing.assert_allclose(vals, d, rtol=1e-5)
    else:  # time = distance / speed, speed in [min_speed, 1]
        assert (vals >= d * (1 - 1e-5)).all() and (vals <= d / GoalFieldConfig().min_speed * (1 + 1e-5)).all()
    assert np.isinf(np.delete(field.values.ravel(), i * wmap.shape[1] + j)).all()
