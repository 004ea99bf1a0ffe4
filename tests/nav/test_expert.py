import dataclasses

import numpy as np
import pytest

from navol.errors import ConfigError, InputError, PlanningError
from navol.nav.expert import Expert, ExpertConfig
from navol.nav.postprocess import RAW, PostprocessConfig
from navol.nav.walkable import WalkableMap
from tests.conftest import make_room


@pytest.fixture(scope="module")
def clutter_map():
    rng = np.random.default_rng(3)
    boxes = []
    for _ in range(10):
        x, y = rng.uniform(1.0, 7.0, 2)
        sx, sy = rng.uniform(0.3, 1.2, 2)
        boxes.append(((x, y, 0.0), (x + sx, y + sy, 1.5)))
    return WalkableMap.build(make_room(9.0, boxes=boxes), 0, 0.2, 1.0)


def _query(ex, wmap, poses, goals):
    goals = np.asarray(goals, float)
    fields = [ex.field(wmap, g) for g in goals]
    return ex.query(np.asarray(poses, float), goals, fields, wmap)


@pytest.mark.parametrize("cost", ["geodesic", "clearance"])
def test_frames_goal_on_the_left(room, cost):
    wmap = WalkableMap.build(room, 0, 0.2, 1.0)
    lab = _query(Expert(ExpertConfig(cost=cost)), wmap, [[4.0, 3.0, np.pi / 2]], [[1.0, 3.0]])
    wp = lab.waypoints[0]
    assert lab.valid[0] and wp.shape == (24, 3) and wp.dtype == np.float32
    assert (wp[:, 1] > 0).all() and np.abs(wp[:, 0]).max() < 0.05
    np.testing.assert_allclose(wp[:, 2], np.pi / 2, atol=0.05)  # heading left in the base frame
    np.testing.assert_allclose(wp[0, :2], [0.0, 0.25], atol=0.02)  # first waypoint = first step ahead
    np.testing.assert_allclose(wp[-1, :2], [0.0, 3.0], atol=0.02)  # ends at the goal, padded with it
    assert (np.abs(wp[12:, 1] - 3.0) < 0.02).all()


def test_corridor_spacing_and_cumulative_waypoints(corridor_map):
    ex = Expert(ExpertConfig(cost="geodesic"))
    lab = _query(ex, corridor_map, [[1.0, 0.8, 0.0]], [[7.5, 0.8]])
    wp = lab.waypoints[0]
    np.testing.assert_allclose(wp[:, 0], 0.25 * np.arange(1, 25), atol=1e-4)
    np.testing.assert_allclose(wp[:, 1:], 0.0, atol=1e-4)
    assert lab.reached_goal[0] and lab.num_keypoints[0] == 2  # 6.5 m < 6 m window + 1 m margin
    assert abs(lab.cost_to_go[0] - 6.5) < 0.02 and lab.safety[0] == pytest.approx(0.0, abs=1e-3)


def test_unreachable_goal_invalid_or_raises(islands_map):
    poses, goals = [[2.0, 4.0, 0.0], [6.0, 2.0, 0.0]], [[6.0, 4.0], [6.0, 4.0]]
    lab = _query(Expert(), islands_map, poses, goals)
    assert lab.valid.tolist() == [False, True]
    assert np.isinf(lab.cost_to_go[0]) and "unreachable" in lab.reason[0]
    assert (lab.waypoints[0] == 0).all()
    with pytest.raises(PlanningError, match=r"agent 0 on room\[level 0\]"):
        _query(Expert(ExpertConfig(on_failure="raise")), islands_map, poses, goals)


def test_pose_touching_obstacle_is_snapped(l_map):
    lab = _query(Expert(), l_map, [[1.0, 2.0 - 0.1, 0.0]], [[5.0, 1.0]])  # 0.1 m from the block < radius
    assert lab.valid[0]


def test_goal_must_match_field(l_map):
    ex = Expert()
    f = ex.field(l_map, np.array([5.0, 1.0]))
    with pytest.raises(InputError, match="is not the goal of its field"):
        ex.query(np.array([[1.0, 1.0, 0.0]]), np.array([[4.0, 1.0]]), [f])


SWITCHES = [dataclasses.replace(PostprocessConfig(), **kw) for kw in
            ({}, {"line_search": False}, {"resample": False}, {"spline": False}, {"project": False},
             {"spline": False, "project": False})] + [RAW]


@pytest.mark.parametrize("post", SWITCHES, ids=lambda p: "-".join(
    k for k in ("line_search", "resample", "spline", "project") if getattr(p, k)) or "raw")
def test_every_postprocess_combination_stays_free(clutter_map, post):
    rng = np.random.default_rng(7)
    free = np.argwhere(clutter_map.free & (clutter_map.islands == 0))
    pick = lambda k: clutter_map.grid_to_world(free[rng.integers(len(free), size=k)][:, ::-1])
    ex = Expert(ExpertConfig(cost="geodesic", postprocess=post))
    poses = np.concatenate([pick(48), np.zeros((48, 1))], 1)
    goals = pick(48)
    p = ex.plan(poses, [ex.field(clutter_map, g) for g in goals], clutter_map)
    assert p.ok.mean() > 0.95
    assert clutter_map.is_free(p.xy[p.ok].reshape(-1, 2)).all()


@pytest.mark.parametrize("cost", ["geodesic", "clearance"])
def test_outputs_always_on_free_space_random_pairs(clutter_map, cost):
    rng = np.random.default_rng(0)
    free = np.argwhere(clutter_map.free & (clutter_map.islands == 0))
    pick = lambda k: clutter_map.grid_to_world(free[rng.integers(len(free), size=k)][:, ::-1])
    ex = Expert(ExpertConfig(cost=cost))
    n = 96
    poses = np.concatenate([pick(n), rng.uniform(-np.pi, np.pi, (n, 1))], 1)
    lab = _query(ex, clutter_map, poses, pick(n))
    assert lab.valid.mean() > 0.97, set(lab.reason)
    from navol.geometry import base_to_world
    world = base_to_world(lab.waypoints[lab.valid, :, :2].astype(np.float64), poses[lab.valid])
    assert clutter_map.is_free(world.reshape(-1, 2)).all()
    # consecutive waypoints are ~0.25 m apart along the path (never more)
    steps = np.linalg.norm(np.diff(np.concatenate([poses[lab.valid, None, :2], world], 1), axis=1), axis=-1)
    assert steps.max() < 0.25 + 0.08


@pytest.mark.parametrize("cost", ["geodesic", "clearance"])
def test_batch_equals_single_queries_across_maps(l_map, u_map, corridor_map, cost):
    ex = Expert(ExpertConfig(cost=cost))
    small = l_map.with_agent(0.1, 1.0)
    maps = [l_map, corridor_map, small, u_map]  # different shapes, radii and scenes in one call
    poses = np.array([[5.0, 1.0, 0.3], [1.0, 0.8, -1.0], [5.0, 1.0, 0.3], [1.0, 1.5, 2.0]])
    goals = np.array([[1.0, 5.0], [6.0, 1.0], [1.0, 5.0], [1.0, 4.5]])
    fields = [ex.field(m, g) for m, g in zip(maps, goals)]
    batch = ex.query(poses, goals, fields, maps)
    assert batch.valid.all()
    for k in range(4):
        one = Expert(ex.cfg).query(poses[k:k + 1], goals[k:k + 1], [fields[k]], maps[k])
        np.testing.assert_allclose(batch.waypoints[k], one.waypoints[0], atol=1e-5)
    assert not np.allclose(batch.waypoints[0], batch.waypoints[2], atol=1e-3)  # radius matters


def test_postprocessing_moves_away_from_corners_and_raw_ablation(l_map):
    poses, goals = [[5.0, 1.0, 0.0]], [[1.0, 5.0]]
    geo = ExpertConfig(cost="geodesic")
    full = Expert(geo).plan(np.array(poses), [Expert(geo).field(l_map, np.array(goals[0]))], num_waypoints=40)
    raw = Expert(dataclasses.replace(geo, postprocess=RAW)).plan(
        np.array(poses), [Expert(geo).field(l_map, np.array(goals[0]))], num_waypoints=40)
    c_full = l_map.clearance_at(full.xy[0]).min()
    c_raw = l_map.clearance_at(raw.xy[0]).min()
    assert c_full > c_raw + 0.03
    # raw outputs lie on the raw keypoint polyline
    kp = raw.raw.points[0, : raw.raw.count[0]]
    for p in raw.xy[0]:
        d = min(_seg_dist(p, kp[i], kp[i + 1]) for i in range(len(kp) - 1))
        assert d < 1e-6


def _seg_dist(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t * (b - a)))


def test_config_validation():
    with pytest.raises(ConfigError, match="ExpertConfig.on_failure"):
        ExpertConfig(on_failure="ignore")
    with pytest.raises(ConfigError, match="ExpertConfig.cost"):
        ExpertConfig(cost="euclid")


def test_at_goal_labels_stay_put(room):
    wmap = WalkableMap.build(room, 0, 0.2, 1.0)
    lab = _query(Expert(), wmap, [[3.0, 3.0, 1.0]], [[3.0, 3.0]])
    assert lab.valid[0] and lab.reached_goal[0]
    np.testing.assert_allclose(lab.waypoints[0], 0.0, atol=1e-6)  # at the goal, same heading


def test_pose_deep_inside_obstacle_is_invalid(l_map):
    lab = _query(Expert(), l_map, [[4.0, 4.0, 0.0]], [[1.0, 1.0]])
    assert not lab.valid[0] and "inside obstacles" in lab.reason[0]


def test_clearance_cost_keeps_labels_farther_from_obstacles(clutter_map):
    rng = np.random.default_rng(11)
    free = np.argwhere(clutter_map.free & (clutter_map.islands == 0))
    pick = lambda k: clutter_map.grid_to_world(free[rng.integers(len(free), size=k)][:, ::-1])
    poses = np.concatenate([pick(64), np.zeros((64, 1))], 1)
    goals = pick(64)
    mins = {}
    for cost in ("geodesic", "clearance"):
        ex = Expert(ExpertConfig(cost=cost))
        p = ex.plan(poses, [ex.field(clutter_map, g) for g in goals], clutter_map)
        mins[cost] = clutter_map.clearance_at(p.xy.reshape(-1, 2)).reshape(64, -1).min(1)
    assert np.median(mins["clearance"]) > np.median(mins["geodesic"]) + 0.03


def test_pose_off_the_map_is_invalid_not_a_crash(l_map):
    lab = _query(Expert(), l_map, [[-50.0, 80.0, 0.0], [5.0, 1.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]])
    assert lab.valid.tolist() == [False, True]


def test_empty_batch(l_map):
    lab = Expert().query(np.zeros((0, 3)), np.zeros((0, 2)), [], l_map)
    assert lab.waypoints.shape == (0, 24, 3) and lab.valid.shape == (0,)
