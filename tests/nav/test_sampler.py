import numpy as np
import pytest

from navol.errors import ConfigError, PlanningError
from navol.nav.path import geodesic_distance
from navol.nav.sampler import EpisodeSampler, EpisodeSamplerConfig


def test_two_islands_never_paired_and_constraints_hold(islands_map):
    cfg = EpisodeSamplerConfig(min_geodesic=1.0, max_geodesic=6.0, min_keypoints=2, starts_per_goal=16)
    eps = EpisodeSampler(cfg).sample(islands_map, np.random.default_rng(0), 20)
    assert len(eps) == 20
    sides = set()
    for e in eps:
        s_isl, g_isl = islands_map.island_at(np.stack([e.start[:2], e.goal]))
        assert s_isl == g_isl == e.island
        sides.add(e.island)
        assert 1.0 <= e.geodesic_length <= 6.0
        assert -np.pi < e.start[2] <= np.pi
    assert sides == {0, 1}  # both islands are used, never mixed


def test_seeded_and_min_keypoints(u_map):
    cfg = EpisodeSamplerConfig(min_geodesic=2.0, min_keypoints=4, yaw_offset=0.0, starts_per_goal=32)
    a = EpisodeSampler(cfg).sample(u_map, np.random.default_rng(5), 4)
    b = EpisodeSampler(cfg).sample(u_map, np.random.default_rng(5), 4)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.start, y.start)
        np.testing.assert_array_equal(x.goal, y.goal)
    for e in a:
        assert e.num_keypoints >= 4  # two corners around the wall's end: one side to the other
        assert (e.start[1] - 3.0) * (e.goal[1] - 3.0) < 0
        assert abs(geodesic_distance(u_map, e.start[:2], e.goal) - e.geodesic_length) < 0.1


def test_initial_yaw_along_first_segment(corridor_map):
    cfg = EpisodeSamplerConfig(min_geodesic=3.0, min_keypoints=2, yaw_offset=0.0)
    for e in EpisodeSampler(cfg).sample(corridor_map, np.random.default_rng(1), 5):
        d = e.goal - e.start[:2]
        assert abs(np.angle(np.exp(1j * (np.arctan2(d[1], d[0]) - e.start[2])))) < 0.05


def test_impossible_request_names_the_scene(corridor_map):
    cfg = EpisodeSamplerConfig(min_geodesic=1.0, min_keypoints=5, max_goal_tries=5, starts_per_goal=8)
    with pytest.raises(PlanningError, match=r"corridor\[level 0\]: found only 0 of 3"):
        EpisodeSampler(cfg).sample(corridor_map, np.random.default_rng(0), 3)


def test_config_validation():
    with pytest.raises(ConfigError, match="max_geodesic"):
        EpisodeSamplerConfig(min_geodesic=5.0, max_geodesic=4.0)


def test_island_span_measures_the_longest_geodesic(corridor_map, l_map):
    from navol.nav.sampler import island_span

    span = island_span(corridor_map)  # free 7.4 x 1.0 m: its diagonal is 7.47 m
    assert 7.2 < span < 7.6
    # the L: arms 2 m wide, free from 0.3 to 5.7 m; its ends are ~ 2 x 4.4 m apart around the corner
    assert 8.0 < island_span(l_map) < 9.5


def test_a_room_too_small_for_min_geodesic_says_so(corridor_map):
    cfg = EpisodeSamplerConfig(min_geodesic=8.0, max_geodesic=9.0, min_keypoints=2, max_goal_tries=3)
    with pytest.raises(PlanningError, match="too small for the pair constraints: the longest geodesic") as ei:
        EpisodeSampler(cfg).sample(corridor_map, np.random.default_rng(0), 2)
    assert "corridor" in str(ei.value) and "< min_geodesic 8.0 m" in str(ei.value)


def test_contact_starts_lie_against_an_obstacle_and_face_it(u_map):
    cfg = EpisodeSamplerConfig(min_geodesic=2.0, min_keypoints=2, starts_per_goal=32, contact_start_prob=1.0,
                               contact_margin=0.05, contact_yaw_jitter=0.0)
    eps = EpisodeSampler(cfg).sample(u_map, np.random.default_rng(3), 12)
    assert len(eps) == 12 and all(e.contact for e in eps)
    xy = np.stack([e.start[:2] for e in eps])
    assert u_map.is_free(xy).all()
    # within the band (a cell's half-diagonal of slack: the start is jittered inside its cell)
    assert (u_map.clearance_at(xy) <= u_map.agent_radius + 0.05 + 0.71 * u_map.resolution).all()
    # facing the obstacle: a step along the heading loses clearance, a step back gains it
    head = np.stack([np.cos([e.start[2] for e in eps]), np.sin([e.start[2] for e in eps])], -1)
    step = 2 * u_map.resolution
    assert (u_map.clearance_at(xy + step * head) < u_map.clearance_at(xy - step * head)).all()
    for e in eps:
        assert 2.0 <= e.geodesic_length <= cfg.max_geodesic


def test_contact_start_share_and_yaw_jitter(u_map):
    cfg = EpisodeSamplerConfig(min_geodesic=2.0, min_keypoints=2, starts_per_goal=32, contact_start_prob=0.5,
                               contact_yaw_jitter=np.deg2rad(30))
    eps = EpisodeSampler(cfg).sample(u_map, np.random.default_rng(0), 60)
    flags = np.array([e.contact for e in eps])
    assert 0.3 < flags.mean() < 0.7  # 60 fair coin draws: a 4-sigma band
    contact = np.stack([e.start for e in eps if e.contact])
    off = np.angle(np.exp(1j * (contact[:, 2] - u_map.obstacle_direction(contact[:, :2]))))
    assert np.abs(off).max() <= np.deg2rad(30) + 1e-9 and np.abs(off).max() > np.deg2rad(10)
    open_xy = np.stack([e.start[:2] for e in eps if not e.contact])
    assert (u_map.clearance_at(open_xy) > u_map.agent_radius + 0.2).any()  # the others come from all free cells


def test_no_contact_share_leaves_the_draws_unchanged(u_map):
    base = EpisodeSamplerConfig(min_geodesic=2.0, min_keypoints=2, starts_per_goal=16)
    a = EpisodeSampler(base).sample(u_map, np.random.default_rng(9), 6)
    b = EpisodeSampler(EpisodeSamplerConfig(min_geodesic=2.0, min_keypoints=2, starts_per_goal=16,
                                            contact_margin=0.2, contact_yaw_jitter=1.0)).sample(
        u_map, np.random.default_rng(9), 6)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.start, y.start)
        assert not x.contact and not y.contact


def test_obstacle_direction_points_at_the_nearest_wall(corridor_map):
    # corridor along +x, walls at y = 0.1 and y = 1.5 (inner faces)
    xy = np.array([[4.0, 0.45], [4.0, 1.15]])
    np.testing.assert_allclose(corridor_map.obstacle_direction(xy), [-np.pi / 2, np.pi / 2], atol=0.05)


def test_contact_config_validation():
    with pytest.raises(ConfigError, match="contact_start_prob"):
        EpisodeSamplerConfig(contact_start_prob=1.5)
    with pytest.raises(ConfigError, match="contact_margin"):
        EpisodeSamplerConfig(contact_margin=0.0)
    with pytest.raises(ConfigError, match="contact_yaw_jitter"):
        EpisodeSamplerConfig(contact_yaw_jitter=4.0)
