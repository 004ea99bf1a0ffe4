import numpy as np
import pytest

from navol.errors import InputError
from navol.nav.safety import SafetyConfig, safety_score, trajectory_safety


def test_safety_score_hand_computed():
    d = np.array([[0.2, 0.6, 1.0], [1.0, 0.8, 0.4], [0.6, 0.6, 0.6]], np.float32)
    s = safety_score(d)
    np.testing.assert_allclose(s, [-1 + 0.1 * 0.8, -1 + 0.1 * -0.6, 0.0], atol=1e-6)
    m = safety_score(d, reduce="mean")
    np.testing.assert_allclose(m, [-1 / 3 + 0.08, -1 / 3 - 0.06, 0.0], atol=1e-6)
    assert s.dtype == np.float32
    np.testing.assert_allclose(safety_score(d, d_safe=0.1, alpha=1.0), [0.8, -0.6, 0.0], atol=1e-6)
    assert safety_score(np.zeros((2, 4, 5))).shape == (2, 4)
    with pytest.raises(InputError):
        safety_score(d, reduce="max")


def test_trajectory_safety_from_clearance(corridor_map):
    # along the centre line of a 1.6 m corridor (walls 0.1 m): clearance 0.7 everywhere -> 0
    poses = np.array([[1.0, 0.8, 0.0], [1.0, 0.8, np.pi / 2]])
    k = np.arange(1, 9)[:, None] * 0.25
    traj = np.zeros((2, 8, 3))
    traj[:, :, 0] = k[:, 0]
    s = trajectory_safety(corridor_map, poses, traj)
    assert s[0] == pytest.approx(0.0, abs=1e-3)
    # second robot faces the wall: distances fall from 0.7 to 0 -> 6 unsafe points, progress -0.7
    d = corridor_map.clearance_at(np.stack([np.full(8, 1.0), 0.8 + k[:, 0]], 1))
    assert s[1] == pytest.approx(safety_score(d[None])[0], abs=1e-5) and s[1] < -4
    multi = trajectory_safety(corridor_map, poses, np.stack([traj, traj], 1), SafetyConfig(reduce="mean"))
    assert multi.shape == (2, 2)
