import numpy as np

from navol.nav.goal_field import GoalField
from navol.nav.grid_batch import GridBank
from navol.nav.path import Polylines, polyline_lengths, raw_paths, sample_polyline
from navol.nav.walkable import WalkableMap
from tests.nav.conftest import table_room


def _raw(wmap, start, goal, cost="geodesic"):
    f = GoalField.compute(wmap, np.array(goal, float), cost)
    lines, reached = raw_paths(wmap, f, np.array([start], float), 50.0)
    return lines, reached


def _turning(points):
    d = np.diff(points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.abs(np.angle(np.exp(1j * np.diff(h)))).sum()


def test_straight_corridor_has_no_corner(corridor_map):
    lines, reached = _raw(corridor_map, (1.0, 0.8), (7.0, 0.8))
    assert reached[0] and lines.count[0] == 2 and lines.corners()[0] == 0
    np.testing.assert_allclose(lines.points[0, -1], [7.0, 0.8])
    assert abs(polyline_lengths(lines)[0] - 6.0) < 1e-6


def test_l_turn_has_one_corner(l_map):
    lines, reached = _raw(l_map, (5.0, 1.0), (1.0, 5.0))
    assert reached[0]
    assert lines.corners(merge_dist=0.3)[0] == 1
    corner = lines.points[0, 1]
    assert np.linalg.norm(corner - 2.0) < 0.35  # wraps the block corner (2, 2)
    assert (l_map.clearance_at(lines.points[0, : lines.count[0]]) > l_map.agent_radius - 0.005).all()  # sub-cell


def test_u_turn_turns_around(u_map):
    lines, reached = _raw(u_map, (1.0, 1.5), (1.0, 4.5))
    pts = lines.points[0, : lines.count[0]]
    assert reached[0] and lines.corners()[0] >= 2  # wraps both rounded corners of the wall's end
    assert lines.corners(merge_dist=0.3)[0] >= 1  # ... which are one turn at 0.3 m merging
    assert pts[:, 0].max() > 4.5  # goes around the wall's end at x = 4.5
    d = np.diff(pts, axis=0)
    assert d[0, 0] > 0 and d[-1, 0] < 0  # heads right, comes back left
    assert abs(_turning(pts) - 2 * np.arctan2(3.575, 1.175)) < 0.05  # turns ~144 deg in total


def test_exact_mode_is_shorter_and_stays_free(l_map):
    f = GoalField.compute(l_map, np.array([1.0, 5.0]))
    fast, _ = raw_paths(l_map, f, np.array([[5.0, 1.0], [5.5, 0.5]]), 50.0, exact=False)
    exact, _ = raw_paths(l_map, f, np.array([[5.0, 1.0], [5.5, 0.5]]), 50.0, exact=True)
    assert (polyline_lengths(exact) <= polyline_lengths(fast) + 1e-9).all()
    # sub-cell: the tightened corner may graze between cell centres, never deeper than a few mm
    for k in range(2):
        pts = exact.points[k, : exact.count[k]]
        seg = np.concatenate([pts[i] + np.linspace(0, 1, 50)[:, None] * (pts[i + 1] - pts[i])
                              for i in range(len(pts) - 1)])
        assert l_map.clearance_at(seg).min() > l_map.agent_radius - 0.01


def test_unreachable_start_does_not_reach(islands_map):
    lines, reached = _raw(islands_map, (2.0, 4.0), (6.0, 4.0))
    assert not reached[0] and lines.count[0] == 1


def test_table_passable_only_for_short_agent():
    tall = WalkableMap.build(table_room(), 0, 0.15, 1.0)
    short = tall.with_agent(0.15, 0.5)
    a, b = (2.5, 0.6), (2.5, 4.4)
    lt, _ = _raw(tall, a, b)
    ls, _ = _raw(short, a, b)
    assert ls.count[0] == 2 and abs(polyline_lengths(ls)[0] - 3.8) < 1e-6  # straight under the table
    assert lt.corners()[0] >= 1 and polyline_lengths(lt)[0] > 4.5


def test_sample_polyline_arc_length_and_heading():
    pts = np.array([[[0, 0], [1, 0], [1, 1], [1, 1]]], float)
    xy, h = sample_polyline(pts, np.array([[0.5, 1.5, 5.0]]))
    np.testing.assert_allclose(xy[0], [[0.5, 0], [1, 0.5], [1, 1]])
    np.testing.assert_allclose(h[0], [0, np.pi / 2, np.pi / 2])
    lines = Polylines(pts, np.array([3]))
    assert polyline_lengths(lines)[0] == 2.0 and lines.corners()[0] == 1


def test_grid_bank_reuses_slots_and_evicts():
    bank = GridBank()
    a, b, c = (np.full((3, 4), v, np.float32) for v in (1, 2, 3))
    off = bank.offsets([a, b, a])
    assert off[0] == off[2] != off[1]
    assert bank.flat[off[1]] == 2.0
    off2 = bank.offsets([a, c])
    assert off2[0] == off[0] and bank.flat[off2[1]] == 3.0
    big = np.full((5, 5), 7, np.float32)  # larger grid: slots grow
    off3 = bank.offsets([big, a])
    assert bank.flat[off3[0] + 24] == 7.0 and bank.flat[off3[1] + 11] == 1.0 and np.isinf(bank.flat[off3[1] + 12])
