import numpy as np
import pytest

from navol.errors import ConfigError, InputError
from navol.nav.walkable import WalkableMap
from navol.sim.robot import DiffDriveRobot, MapCollider, RobotConfig, body_velocity, wheel_speeds
from tests.conftest import make_room

BOXES = [((2.0, 2.0, 0.0), (3.0, 3.0, 1.0)), ((4.0, 1.0, 0.0), (4.5, 4.5, 0.8))]


@pytest.fixture(scope="module")
def wmap():
    return WalkableMap.build(make_room(6.0, boxes=BOXES), 0, agent_radius=0.2, agent_height=0.5)


def box_distance(xy):
    """Exact planar distance [m] from points (N, 2) to the nearest box footprint or wall face."""
    d = np.full(len(xy), np.inf)
    for lo, hi in BOXES + [((0, 0, 0), (6, 0.1, 1)), ((0, 5.9, 0), (6, 6, 1)), ((0, 0, 0), (0.1, 6, 1)),
                           ((5.9, 0, 0), (6, 6, 1))]:
        dx = np.maximum(np.maximum(lo[0] - xy[:, 0], xy[:, 0] - hi[0]), 0)
        dy = np.maximum(np.maximum(lo[1] - xy[:, 1], xy[:, 1] - hi[1]), 0)
        d = np.minimum(d, np.hypot(dx, dy))
    return d


def test_free_motion_integrates_the_unicycle(wmap):
    r = DiffDriveRobot(2, RobotConfig(), MapCollider([wmap, wmap]))
    r.reset([0, 1], np.array([[1.0, 1.0, 0.0], [1.0, 5.0, 0.0]]))
    res = r.step(np.array([[0.5, 0.0], [0.0, 0.5]]))
    np.testing.assert_allclose(r.poses[0], [1.075, 1.0, 0.0], atol=1e-9)      # 0.5 m/s * 0.15 s
    np.testing.assert_allclose(r.poses[1], [1.0, 5.0, 0.075], atol=1e-9)
    np.testing.assert_allclose(res.distance, [0.075, 0.0], atol=1e-9)
    assert not res.collided.any()
    # limits clip the command
    r.step(np.array([[2.0, 3.0], [-1.0, -3.0]]))
    np.testing.assert_allclose(r.vel, [[0.5, 0.5], [0.0, -0.5]])


def test_acceleration_limits_ramp_the_speed(wmap):
    r = DiffDriveRobot(1, RobotConfig(accel_max=1.0), MapCollider([wmap]))
    r.reset([0], np.array([[1.0, 1.0, 0.0]]))
    r.step(np.array([[0.5, 0.0]]))
    assert r.vel[0, 0] == pytest.approx(0.15)


@pytest.mark.parametrize("mode", ["stop", "slide"])
def test_long_random_drives_never_end_inside_an_obstacle(wmap, mode):
    rng = np.random.default_rng(3)
    n = 12
    r = DiffDriveRobot(n, RobotConfig(collision=mode), MapCollider([wmap] * n))
    free = np.argwhere(wmap.free)
    cells = free[rng.choice(len(free), n)]
    start = np.stack([wmap.origin[0] + cells[:, 1] * wmap.resolution, wmap.origin[1] + cells[:, 0] * wmap.resolution,
                      rng.uniform(-np.pi, np.pi, n)], 1)
    r.reset(np.arange(n), start)
    collisions = 0
    for _ in range(300):
        res = r.step(np.stack([rng.uniform(0.2, 0.5, n), rng.uniform(-0.5, 0.5, n)], 1))
        collisions += res.collided.sum()
        # the collider's tolerance is half a cell (MapCollider doc); the geometry itself is
        # never closer than the radius minus one cell (grid discretisation + tolerance)
        assert np.all(wmap.clearance_at(r.poses[:, :2]) >= wmap.agent_radius - 0.5 * wmap.resolution - 1e-6)
        assert np.all(box_distance(r.poses[:, :2]) >= wmap.agent_radius - wmap.resolution)
    assert collisions > 0   # the drives did push into obstacles


def test_slide_keeps_moving_along_a_wall_and_stop_does_not(wmap):
    # heading 20 deg into the bottom wall (inner face y = 0.1) from just above contact
    rs = DiffDriveRobot(1, RobotConfig(collision="slide"), MapCollider([wmap]))
    rt = DiffDriveRobot(1, RobotConfig(collision="stop"), MapCollider([wmap]))
    for rob in (rs, rt):
        rob.reset([0], np.array([[1.0, 0.33, -0.35]]))
        hit = False
        for _ in range(10):
            hit |= bool(rob.step(np.array([[0.5, 0.0]])).collided[0])
        assert hit
        assert wmap.clearance_at(rob.poses[:, :2])[0] >= 0.2 - 0.5 * wmap.resolution - 1e-6
    assert rs.poses[0, 0] - 1.0 > 0.5 and rt.poses[0, 0] - 1.0 < 0.25


def test_packed_collider_matches_the_maps(wmap):
    other = wmap.with_agent(0.3, 0.5)
    col = MapCollider([wmap, other, wmap], tolerance=0.0)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 6.5, (300, 2))
    ids = rng.integers(0, 3, 300)
    want = np.where(ids == 1, other.clearance_at(xy) - 0.3, wmap.clearance_at(xy) - 0.2)
    np.testing.assert_allclose(col.clearance(xy, ids), want, atol=1e-6)


def test_wheel_kinematics_round_trip():
    cfg = RobotConfig()
    w = wheel_speeds(np.array([0.5, 0.0]), np.array([0.0, 0.5]), cfg)
    np.testing.assert_allclose(w[0], [0.5 / 0.0591] * 2)
    np.testing.assert_allclose(w[1], [-0.5 * 0.11308 / 0.0591, 0.5 * 0.11308 / 0.0591])
    np.testing.assert_allclose(body_velocity(w, cfg), [[0.5, 0.0], [0.0, 0.5]])


def test_camera_shake_scales_with_speed(wmap):
    rng = np.random.default_rng(0)
    r = DiffDriveRobot(2, RobotConfig(shake_height_std=0.01, shake_pitch_std_deg=1.0), MapCollider([wmap] * 2))
    r.reset([0, 1], np.array([[1.0, 1.0, 0.0], [1.0, 5.0, 0.0]]))
    r.step(np.array([[0.5, 0.0], [0.0, 0.0]]))
    s = np.stack([r.camera_shake(rng) for _ in range(200)])
    assert np.all(s[:, 1] == 0) and 0.005 < s[:, 0, 0].std() < 0.015
    assert np.all(DiffDriveRobot(1).camera_shake(rng) == 0)


def test_misuse_raises(wmap):
    with pytest.raises(ConfigError, match="RobotConfig.control_dt"):
        RobotConfig(control_dt=0.155)
    with pytest.raises(InputError, match="no collider"):
        DiffDriveRobot(1).step(np.zeros((1, 2)))
    with pytest.raises(InputError, match="cmds"):
        DiffDriveRobot(1, collider=MapCollider([wmap])).step(np.zeros((2, 2)))
