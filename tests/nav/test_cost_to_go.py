"""Cost-to-go probes: the gain of a straight move toward the goal per direction, on tiny scenes with known answers."""

import numpy as np
import pytest

from navol.errors import ConfigError, InputError
from navol.nav.cost_to_go import CostToGoConfig, cost_to_go_probes
from navol.nav.goal_field import GoalField

FOUR = CostToGoConfig(num_bearings=4, fov_deg=360.0, radius=1.0)  # behind, right, ahead, left


def test_a_corridor_ahead_gains_the_move_and_walls_and_retreat_score_one(corridor_map):
    # corridor 8 x 1.6 m (centre free for y in (0.3, 1.3)), goal at its far end
    field = GoalField.compute(corridor_map, np.array([7.0, 0.8]))
    p = cost_to_go_probes(field, np.array([[3.0, 0.8, 0.0], [3.0, 0.8, np.pi]]), FOUR)
    assert p.dtype == np.float32 and p.shape == (2, 4)
    np.testing.assert_allclose(p[0], [1.0, 1.0, -1.0, 1.0], atol=0.05)  # back, wall, 1 m closer, wall
    np.testing.assert_allclose(p[1], [-1.0, 1.0, 1.0, 1.0], atol=0.05)  # turned round: the gain is behind


def test_behind_a_wall_the_way_round_scores_best_and_the_wall_is_blocked(u_map):
    # 6 m room, a wall from x = 0 to 4.5 at y = 3; the goal lies behind it, the way round is to the right (+x)
    field = GoalField.compute(u_map, np.array([2.0, 4.5]))
    behind, right, ahead, left = cost_to_go_probes(field, np.array([[2.0, 2.0, np.pi / 2]]), FOUR)[0]
    assert ahead == 1.0  # 0.7 m to the inflated wall: the 1 m move does not fit
    assert right < -0.8 and left > 0.8 and 0.0 < behind < 1.0  # toward the gap, the closed end, back a little
    # facing the gap, the same pose's probes turn with the heading (base frame)
    turned = cost_to_go_probes(field, np.array([[2.0, 2.0, 0.0]]), FOUR)[0]
    np.testing.assert_allclose(turned, [left, behind, right, ahead], atol=1e-6)


def test_no_cost_at_the_pose_gives_zeros_and_bad_input_is_refused(islands_map):
    field = GoalField.compute(islands_map, np.array([6.0, 4.0]))  # the right island; the left one has no cost
    p = cost_to_go_probes(field, np.array([[2.0, 4.0, 0.0], [6.0, 2.0, 0.0]]), FOUR)
    np.testing.assert_array_equal(p[0], 0.0)
    assert np.isfinite(p[1]).all() and (p[1] != 0).any()
    assert cost_to_go_probes(field, np.zeros((2, 3)), CostToGoConfig()).shape == (2, 0)
    with pytest.raises(InputError, match="poses must be finite"):
        cost_to_go_probes(field, np.array([[np.nan, 0.0, 0.0]]), FOUR)
    with pytest.raises(InputError, match="poses must be finite"):
        cost_to_go_probes(field, np.zeros((2, 2)), FOUR)


def test_config_validation():
    for kw, name in (({"num_bearings": -1}, "num_bearings"), ({"fov_deg": 400.0}, "fov_deg"),
                     ({"radius": 0.0}, "radius")):
        with pytest.raises(ConfigError, match=name):
            CostToGoConfig(**kw)
