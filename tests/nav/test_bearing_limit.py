"""limit_bearing: labels that start behind the robot are rotated to a bearing the tracker turns toward."""

import numpy as np
import pytest

from navol.errors import ConfigError
from navol.nav.bearing_limit import label_bearing, limit_bearing
from navol.nav.expert import Expert, ExpertConfig
from navol.nav.walkable import WalkableMap
from navol.sim.controller import turn_in_place
from navol.sim.robot import RobotConfig


def straight(bearing_deg: float, k: int = 24, step: float = 0.25) -> np.ndarray:
    a = np.deg2rad(bearing_deg)
    s = step * np.arange(1, k + 1)
    return np.stack([s * np.cos(a), s * np.sin(a), np.full(k, a)], -1)[None]


def test_bearing_of_straight_and_short_labels():
    np.testing.assert_allclose(label_bearing(np.concatenate([straight(30), straight(-150)])),
                               np.deg2rad([30, -150]), atol=1e-9)
    short = straight(120, k=1, step=0.2)  # shorter than 0.5 m: its last waypoint counts
    np.testing.assert_allclose(label_bearing(short), np.deg2rad([120]), atol=1e-9)
    assert label_bearing(np.zeros((1, 24, 3)))[0] == 0.0


def test_labels_within_the_limit_are_unchanged():
    wp = np.concatenate([straight(0), straight(95), straight(-60)]).astype(np.float32)
    out = limit_bearing(wp, np.deg2rad(100))
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, wp)


@pytest.mark.parametrize("bearing", [150.0, -170.0, 101.0])
def test_a_label_behind_is_rotated_whole_to_the_limit_on_its_side(bearing):
    # a bent label: 3 steps at `bearing`, then a turn
    wp = straight(bearing)
    wp[0, 3:, :2] = wp[0, 2, :2] + straight(0, k=21)[0, :, :2]
    wp[0, 3:, 2] = 0.0
    out = limit_bearing(wp, np.deg2rad(100))
    np.testing.assert_allclose(label_bearing(out), np.sign(bearing) * np.deg2rad(100), atol=1e-9)
    turn = np.sign(bearing) * np.deg2rad(100) - np.deg2rad(bearing)
    d_in = np.linalg.norm(wp[0, :, None, :2] - wp[0, None, :, :2], axis=-1)
    d_out = np.linalg.norm(out[0, :, None, :2] - out[0, None, :, :2], axis=-1)
    np.testing.assert_allclose(d_out, d_in, atol=1e-9)  # a rigid rotation about the base origin
    np.testing.assert_allclose(np.linalg.norm(out[0, :, :2], axis=1), np.linalg.norm(wp[0, :, :2], axis=1))
    dyaw = np.angle(np.exp(1j * (out[0, :, 2] - wp[0, :, 2])))
    np.testing.assert_allclose(dyaw, turn, atol=1e-9)


def _turned_deg(plan: np.ndarray, steps: int = 30) -> float:
    return float(np.degrees(turn_in_place(plan[0], steps, RobotConfig().control_dt)[0]))


def test_the_tracker_turns_toward_a_limited_label_but_not_toward_the_label_behind():
    behind = straight(160)
    assert abs(_turned_deg(behind)) < 5.0  # stands still: the failure the limit fixes
    assert _turned_deg(limit_bearing(behind, np.deg2rad(100))) > 45.0


def test_expert_limits_labels_behind_and_leaves_the_rest(room):
    wmap = WalkableMap.build(room, 0, 0.2, 1.0)
    poses = np.array([[4.0, 3.0, 0.0], [4.0, 3.0, np.pi]])  # goal at (1, 3): behind, then ahead
    goals = np.array([[1.0, 3.0], [1.0, 3.0]])

    def labels(cfg):
        ex = Expert(cfg)
        return ex.query(poses, goals, [ex.field(wmap, g) for g in goals], wmap)
    planned, limited = labels(ExpertConfig()), labels(ExpertConfig(max_bearing_deg=100.0))
    assert abs(label_bearing(planned.waypoints[:1])[0]) > np.deg2rad(170)
    assert abs(label_bearing(limited.waypoints[:1])[0]) == pytest.approx(np.deg2rad(100), abs=1e-5)
    np.testing.assert_array_equal(limited.waypoints[1], planned.waypoints[1])
    assert limited.valid.all() and np.isfinite(limited.safety).all()


def test_max_bearing_validation():
    with pytest.raises(ConfigError, match="max_bearing_deg"):
        ExpertConfig(max_bearing_deg=0.0)
    with pytest.raises(ConfigError, match="max_bearing_deg"):
        ExpertConfig(max_bearing_deg=200.0)


def test_only_the_rotated_labels_change_and_unwrapped_yaws_elsewhere_stay():
    spiral = straight(20)
    spiral[0, :, 2] = np.linspace(0.5, 9.0, 24)  # cumulative yaw beyond pi (a policy's plan may have it)
    wp = np.concatenate([spiral, straight(150)]).astype(np.float32)
    out = limit_bearing(wp, np.deg2rad(100))
    np.testing.assert_array_equal(out[0], wp[0])
    assert abs(label_bearing(out[1:])[0]) == pytest.approx(np.deg2rad(100), abs=1e-6)
