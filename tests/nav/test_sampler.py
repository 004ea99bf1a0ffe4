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
