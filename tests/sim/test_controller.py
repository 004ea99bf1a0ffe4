import numpy as np
import pytest

from navol.errors import ConfigError, InputError
from navol.sim.controller import MPCConfig, MPCTracker, mpc_cost, reference_points, rollout


def arc_plans(rng, n):
    """n random arcs of 24 waypoints 0.25 m apart in the base frame, some behind the base."""
    curv = rng.uniform(-1.5, 1.5, n)
    rot = rng.uniform(-2.5, 2.5, n)
    s = np.arange(1, 25) * 0.25
    th = curv[:, None] * s
    x, y = np.cumsum(0.25 * np.cos(th), 1), np.cumsum(0.25 * np.sin(th), 1)
    c, sn = np.cos(rot)[:, None], np.sin(rot)[:, None]
    return np.stack([c * x - sn * y, sn * x + c * y, th + rot[:, None]], -1)


def casadi_solve(ref, cfg):
    """The same problem (Euler unicycle, Q, R, bounds) solved by IPOPT, one env at a time,
    from three starts (rest, turning left, turning right); the best local optimum is kept
    (the problem is non-convex: at rest with the plan behind, there is no gradient to turn)."""
    out = []
    for r in ref:
        sols = [_ipopt(r, cfg, w0) for w0 in (0.0, cfg.w_max, -cfg.w_max)]
        out.append(min(sols, key=lambda u: float(mpc_cost(u[None], r[None], cfg)[0])))
    return np.stack(out)


def _ipopt(r, cfg, w0):
    import casadi as ca  # test extra
    t = cfg.horizon
    opti = ca.Opti()
    u = opti.variable(t, 2)
    x = y = th = 0
    j = 0
    for k in range(t):
        x, y, th = x + cfg.dt * u[k, 0] * ca.cos(th), y + cfg.dt * u[k, 0] * ca.sin(th), th + cfg.dt * u[k, 1]
        j += cfg.q_xy * ((x - r[k, 0]) ** 2 + (y - r[k, 1]) ** 2)
        j += cfg.r_v * u[k, 0] ** 2 + cfg.r_w * u[k, 1] ** 2
    opti.minimize(j)
    opti.subject_to(opti.bounded(cfg.v_min, u[:, 0], cfg.v_max))
    opti.subject_to(opti.bounded(-cfg.w_max, u[:, 1], cfg.w_max))
    opti.set_initial(u[:, 1], w0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10, "sb": "yes"})
    return np.array(opti.solve().value(u))


def test_applied_controls_match_casadi_ipopt():
    rng = np.random.default_rng(0)
    cfg = MPCConfig(warm_start=False)
    trajs = arc_plans(rng, 10)
    ref = reference_points(trajs, cfg)
    ours = MPCTracker(10, cfg).solve(ref)
    ipopt = casadi_solve(ref, cfg)
    # Tolerance: applied control within 0.01 m/s and 0.01 rad/s; objective within 0.1 %.
    np.testing.assert_allclose(ours[:, cfg.apply_index], ipopt[:, cfg.apply_index], atol=1e-2)
    c_ours, c_ipopt = mpc_cost(ours, ref, cfg), mpc_cost(ipopt, ref, cfg)
    assert np.all(c_ours <= c_ipopt * 1.001 + 1e-6)


def test_track_applies_the_second_control_and_respects_limits():
    rng = np.random.default_rng(1)
    m = MPCTracker(16)
    cmd = m.track(arc_plans(rng, 16))
    np.testing.assert_array_equal(cmd, m.last_solution[:, 1])
    assert cmd.shape == (16, 2)
    assert np.all((cmd[:, 0] >= 0) & (cmd[:, 0] <= 0.5)) and np.all(np.abs(cmd[:, 1]) <= 0.5)


def test_straight_plan_full_speed_and_sideways_plans_turn_the_right_way():
    s = np.arange(1, 25) * 0.25
    ahead = np.stack([s, 0 * s, 0 * s], -1)
    left = np.stack([0 * s, s, 0 * s + np.pi / 2], -1)
    right = np.stack([0 * s, -s, 0 * s - np.pi / 2], -1)
    stay = np.zeros((24, 3))
    cmd = MPCTracker(4, MPCConfig(warm_start=False)).track(np.stack([ahead, left, right, stay]))
    assert cmd[0, 0] == pytest.approx(0.5, abs=1e-3) and abs(cmd[0, 1]) < 1e-3
    assert cmd[1, 1] == pytest.approx(0.5, abs=1e-3) and cmd[2, 1] == pytest.approx(-0.5, abs=1e-3)
    assert cmd[1, 0] == pytest.approx(cmd[2, 0])
    np.testing.assert_allclose(cmd[3], 0.0, atol=1e-6)


def test_reference_interpolates_six_points_along_the_plan():
    cfg = MPCConfig()
    s = np.arange(1, 25) * 0.25
    ref = reference_points(np.stack([s, 0 * s, 0 * s], -1)[None], cfg)
    np.testing.assert_allclose(ref[0, :, 0], np.arange(1, 16) / 15 * 0.9)
    assert ref[0, -1, 0] == pytest.approx(cfg.num_ref * cfg.ref_spacing)


def test_rollout_and_validation():
    u = np.tile([[0.5, 0.0]], (1, 15, 1))
    assert rollout(u, 0.1)[0, -1, 0] == pytest.approx(0.75)
    with pytest.raises(InputError):
        MPCTracker(2).track(np.zeros((3, 24, 3)))
    with pytest.raises(ConfigError, match="MPCConfig.apply_index"):
        MPCConfig(apply_index=20)


def test_each_env_solution_is_independent_of_the_batch():
    # every env stops iterating on its own convergence: solving it alone gives the same bits
    rng = np.random.default_rng(0)
    n = 12
    trajs = arc_plans(rng, n)
    batch, alone = MPCTracker(n), [MPCTracker(1) for _ in range(n)]
    for _ in range(3):  # warm starts too
        got = batch.track(trajs)
        ref = np.concatenate([alone[i].track(trajs[i:i + 1]) for i in range(n)])
        np.testing.assert_array_equal(got, ref)
