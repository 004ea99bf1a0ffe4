"""``MPCTracker``: a batched model-predictive waypoint tracker for N diff-drive bases.

Problem per env (the unicycle MPC of the NavOL code, LogosRoboticsGroup/NavOL), solved for all envs at once:

    min_U  sum_{k=1..T} (p_k - r_k)^T Q (p_k - r_k) + sum_{k=0..T-1} u_k^T R u_k
    s.t.   x_{k+1} = x_k + dt (v_k cos th_k, v_k sin th_k, w_k),  x_0 = (0, 0, 0)
           v_min <= v_k <= v_max,  |w_k| <= w_max

with unicycle states x = (x, y, th) in the current base frame, T = 15 steps of
dt = 0.1 s, Q = diag(10, 10, 0) (position only), R = diag(0.02, 0.15).

Reference: ``num_ref`` = 6 points ``ref_spacing`` = 0.15 m apart along the plan
(arc length measured from the base, the plan being the base origin followed by
the trajectory's waypoints). The T horizon stages interpolate them linearly in
arc length: stage k (1..T) aims at arc length ``k / T * num_ref * ref_spacing``
(0.06 m per 0.1 s: a carrot slightly faster than v_max, so the base drives at
full speed on straight plans and stops where the plan ends).

Solver: projected Gauss-Newton with an active set on the box constraints, all
envs in one vectorised numpy solve ((N, 2T, 2T) systems), a backtracking line
search per env; multi-start (the previous solution shifted by one step, a
pursuit guess, turning left / right in place) probed for a few iterations, the
best start per env refined.

Applied control: like the anchors, the **second** control of the solution
(``u_1``; ``apply_index`` = 1) is sent to the base: the first one belongs to the
interval already under way while the solve runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navol.config import check_range
from navol.errors import InputError

__all__ = ["MPCConfig", "MPCTracker", "reference_points", "rollout", "mpc_cost", "turn_in_place"]


@dataclass(frozen=True)
class MPCConfig:
    """Horizon, weights, limits and solver settings of the tracker."""

    horizon: int = 15  # MPC steps T
    dt: float = 0.1  # MPC step [s]
    q_xy: float = 10.0  # position weight (Q = diag(q_xy, q_xy, q_yaw))
    q_yaw: float = 0.0  # yaw weight (anchors: 0; the reference yaw is the plan tangent)
    r_v: float = 0.02  # forward-speed weight (R = diag(r_v, r_w))
    r_w: float = 0.15  # yaw-rate weight
    v_min: float = 0.0  # lowest forward speed [m/s]
    v_max: float = 0.5  # highest forward speed [m/s]
    w_max: float = 0.5  # highest |yaw rate| [rad/s]
    num_ref: int = 6  # reference points along the plan
    ref_spacing: float = 0.15  # arc length between reference points [m]
    apply_index: int = 1  # which control of the solution is applied (anchors: 1 = the second)
    iterations: int = 10  # Gauss-Newton iterations per solve
    probe_iterations: int = 2  # iterations run from every start before the best start is refined
    warm_start: bool = True  # start from the previous solution shifted by one step
    tolerance: float = 1e-4  # an env stops iterating when none of its controls changes by this much [m/s, rad/s]

    def __post_init__(self) -> None:
        check_range(self, "horizon", 2, 200)
        check_range(self, "dt", 0.0, lo_open=True)
        for f in ("q_xy", "q_yaw", "r_v", "r_w"):
            check_range(self, f, 0.0)
        check_range(self, "v_max", 0.0, lo_open=True)
        check_range(self, "v_min", -self.v_max, self.v_max)
        check_range(self, "w_max", 0.0, lo_open=True)
        check_range(self, "num_ref", 1, 100)
        check_range(self, "ref_spacing", 0.0, lo_open=True)
        check_range(self, "apply_index", 0, self.horizon - 1)
        check_range(self, "iterations", 1, 200)
        check_range(self, "probe_iterations", 0, 200)
        check_range(self, "tolerance", 0.0)


def _plan_arclength(plan_xy: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and tangent angles at arc lengths s (N, M) of polylines (N, P, 2) (clamped)."""
    seg = np.diff(plan_xy, axis=1)
    ln = np.hypot(seg[..., 0], seg[..., 1])
    cum = np.concatenate([np.zeros((len(plan_xy), 1)), np.cumsum(ln, 1)], 1)
    s = np.minimum(s, cum[:, -1:])
    idx = np.clip((cum[:, None, :] <= s[..., None]).sum(-1) - 1, 0, seg.shape[1] - 1)
    n = np.arange(len(plan_xy))[:, None]
    frac = np.divide(s - cum[n, idx], ln[n, idx], out=np.zeros_like(s), where=ln[n, idx] > 1e-12)
    pts = plan_xy[n, idx] + seg[n, idx] * frac[..., None]
    heading = np.arctan2(seg[n, idx, 1], seg[n, idx, 0])
    return pts, heading


def reference_points(trajs: np.ndarray, cfg: MPCConfig) -> np.ndarray:
    """(N, T, 3) base-frame reference (x, y, yaw) of every horizon stage from plans (N, K, 3).

    The plan is the base origin followed by the K waypoints; see the module doc.
    """
    n = trajs.shape[0]
    plan = np.concatenate([np.zeros((n, 1, 2)), np.asarray(trajs, np.float64)[..., :2]], 1)
    k = np.arange(1, cfg.horizon + 1, dtype=np.float64)
    s = np.broadcast_to(k / cfg.horizon * cfg.num_ref * cfg.ref_spacing, (n, cfg.horizon))
    pts, heading = _plan_arclength(plan, s)
    return np.concatenate([pts, heading[..., None]], -1)


def rollout(u: np.ndarray, dt: float) -> np.ndarray:
    """Unicycle states (N, T + 1, 3) from x_0 = 0 under controls u (N, T, 2) (Euler, step dt)."""
    n, t, _ = u.shape
    th = np.concatenate([np.zeros((n, 1)), np.cumsum(u[..., 1] * dt, 1)], 1)
    vx = u[..., 0] * np.cos(th[:, :-1]) * dt
    vy = u[..., 0] * np.sin(th[:, :-1]) * dt
    x = np.concatenate([np.zeros((n, 1)), np.cumsum(vx, 1)], 1)
    y = np.concatenate([np.zeros((n, 1)), np.cumsum(vy, 1)], 1)
    return np.stack([x, y, th], -1)


def mpc_cost(u: np.ndarray, ref: np.ndarray, cfg: MPCConfig) -> np.ndarray:
    """(N,) objective of controls u (N, T, 2) against reference (N, T, 3)."""
    xs = rollout(u, cfg.dt)[:, 1:]
    e = xs[..., :2] - ref[..., :2]
    c = cfg.q_xy * (e ** 2).sum((1, 2)) + cfg.r_v * (u[..., 0] ** 2).sum(1) + cfg.r_w * (u[..., 1] ** 2).sum(1)
    if cfg.q_yaw > 0:
        dth = np.angle(np.exp(1j * (xs[..., 2] - ref[..., 2])))
        c = c + cfg.q_yaw * (dth ** 2).sum(1)
    return c


class MPCTracker:
    """Batched MPC for ``num_envs`` bases; keeps each env's last solution for warm starts."""

    def __init__(self, num_envs: int, cfg: MPCConfig | None = None):
        self.cfg = cfg or MPCConfig()
        self.num_envs = int(num_envs)
        self._u = np.zeros((self.num_envs, self.cfg.horizon, 2))
        self._lo = np.array([self.cfg.v_min, -self.cfg.w_max])
        self._hi = np.array([self.cfg.v_max, self.cfg.w_max])
        self.last_solution: np.ndarray | None = None

    def reset(self, env_ids: np.ndarray) -> None:
        """Forget the warm start of envs ``env_ids``."""
        self._u[np.asarray(env_ids, np.int64)] = 0.0

    def _jacobian(self, xs: np.ndarray) -> np.ndarray:
        """(N, T, R, T, 2) derivative of x_1..x_T (R = 2 position rows, 3 with yaw weight)
        w.r.t. the controls, analytic: stage k depends on controls j <= k. Each block is
        written into one preallocated array (no stacking copies)."""
        n, t1, _ = xs.shape
        t = t1 - 1
        dt = self.cfg.dt
        low = np.tril(np.ones((t, t)))  # [k, j]
        th = xs[:, :-1, 2]
        x1, y1 = xs[:, 1:, 0], xs[:, 1:, 1]
        jac = np.empty((n, t, 3 if self.cfg.q_yaw > 0 else 2, t, 2))
        np.multiply(dt * np.cos(th)[:, None, :], low, out=jac[:, :, 0, :, 0])
        np.multiply(dt * np.sin(th)[:, None, :], low, out=jac[:, :, 1, :, 0])
        # d x_{k+1} / d w_j = -dt (y_{k+1} - y_{j+1}); d y_{k+1} / d w_j = dt (x_{k+1} - x_{j+1})
        np.multiply(-dt * (y1[:, :, None] - y1[:, None, :]), low, out=jac[:, :, 0, :, 1])
        np.multiply(dt * (x1[:, :, None] - x1[:, None, :]), low, out=jac[:, :, 1, :, 1])
        if self.cfg.q_yaw > 0:
            jac[:, :, 2, :, 0] = 0.0
            jac[:, :, 2, :, 1] = dt * low
        return jac

    def solve(self, ref: np.ndarray, u0: np.ndarray | None = None) -> np.ndarray:
        """Controls (N, T, 2) minimising the objective for references (N, T, 3) from ``u0``.

        Multi-start: ``probe_iterations`` Gauss-Newton iterations from each start of
        :meth:`starts` (all envs x starts in one batch), then the best per env is refined."""
        cfg = self.cfg
        n = ref.shape[0]
        cands = self.starts(ref, u0)
        s = cands.shape[0]
        probe = min(cfg.probe_iterations, cfg.iterations)
        refs = np.broadcast_to(ref, (s,) + ref.shape).reshape((s * n,) + ref.shape[1:])
        u_all = self._gauss_newton(refs, cands.reshape((s * n,) + cands.shape[2:]), probe)
        costs = mpc_cost(u_all, refs, cfg).reshape(s, n)
        u = u_all.reshape(cands.shape)[np.argmin(costs, 0), np.arange(n)]
        return self._gauss_newton(ref, u, cfg.iterations - probe)

    def _gauss_newton(self, ref: np.ndarray, u: np.ndarray, iterations: int) -> np.ndarray:
        """Projected Gauss-Newton with an active set and backtracking, from u (N, T, 2).

        Each env stops iterating once none of its controls moves by ``tolerance`` or more;
        only the others are iterated on, so an env's solution does not depend on the
        other envs of the batch (nor on N)."""
        u = np.clip(u, self._lo, self._hi)
        cost = mpc_cost(u, ref, self.cfg)
        todo = np.arange(ref.shape[0])
        for _ in range(iterations):
            if todo.size == 0:
                break
            ut, rt = u[todo], ref[todo]
            u_new, c_new = self._line_search(ut, self._gn_step(ut, rt), rt, cost[todo])
            moved = np.abs(u_new - ut).reshape(todo.size, -1).max(1) >= self.cfg.tolerance
            u[todo], cost[todo] = u_new, c_new
            todo = todo[moved]
        return u

    def _gn_step(self, u: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(N, 2T) projected Gauss-Newton step of controls u (N, T, 2) for references (N, T, 3)."""
        cfg = self.cfg
        n, t = ref.shape[:2]
        nr = 3 if cfg.q_yaw > 0 else 2
        wq = np.tile(np.array([cfg.q_xy, cfg.q_xy, cfg.q_yaw])[:nr], t)
        rw = np.tile([cfg.r_v, cfg.r_w], t)
        lo, hi = np.tile(self._lo, t), np.tile(self._hi, t)
        eye = np.eye(2 * t)
        xs = rollout(u, cfg.dt)
        err = xs[:, 1:, :nr] - ref[..., :nr]
        if nr == 3:
            err[..., 2] = np.angle(np.exp(1j * err[..., 2]))
        jac = self._jacobian(xs).reshape(n, nr * t, 2 * t)
        wjt = (jac * wq[None, :, None]).transpose(0, 2, 1)
        flat = u.reshape(n, -1)
        grad = (wjt @ err.reshape(n, -1, 1))[..., 0] + rw * flat
        h = wjt @ jac  # the Hessian, then masked, in place (the same operations in the same order)
        h += np.diag(rw)
        h += 1e-6 * eye
        active = ((flat <= lo + 1e-9) & (grad > 0)) | ((flat >= hi - 1e-9) & (grad < 0))
        free = ~active
        h *= free[:, :, None] & free[:, None, :]
        h += eye * active[:, :, None]
        return -np.linalg.solve(h, (grad * free)[..., None])[..., 0]

    def starts(self, ref: np.ndarray, u0: np.ndarray | None) -> np.ndarray:
        """(S, N, T, 2) solver starts: ``u0`` (warm start; zeros if None), a pursuit guess
        (turn towards the last reference point, speed by its bearing), and turning in
        place left / right. Zero controls are a saddle point when the plan is behind the
        base (no gradient to turn), so the turning starts are needed."""
        cfg = self.cfg
        n, t = ref.shape[:2]
        base = np.zeros((n, t, 2)) if u0 is None else u0
        bearing = np.arctan2(ref[:, -1, 1], ref[:, -1, 0])
        pursuit = np.stack([np.broadcast_to((cfg.v_max * np.maximum(np.cos(bearing), 0.0))[:, None], (n, t)),
                            np.broadcast_to(np.clip(bearing / (t * cfg.dt), -cfg.w_max, cfg.w_max)[:, None],
                                            (n, t))], -1)
        left = np.zeros((n, t, 2))
        left[..., 1] = cfg.w_max
        right = -left
        return np.stack([np.clip(c, self._lo, self._hi) for c in (base, pursuit, left, right)])

    def _line_search(self, u, step, ref, cost):
        """Backtracking on the projected step, per env; keeps u where no step decreases the cost."""
        cfg = self.cfg
        n, t = u.shape[:2]
        best_u, best_c = u.copy(), cost.copy()
        done = np.zeros(n, bool)
        for alpha in (1.0, 0.5, 0.25, 0.1):
            cand = np.clip(u + alpha * step.reshape(n, t, 2), self._lo, self._hi)
            c = mpc_cost(cand, ref, cfg)
            better = (~done) & (c < best_c)
            best_u[better], best_c[better] = cand[better], c[better]
            done |= better
            if done.all():
                break
        return best_u, best_c

    def track(self, trajs: np.ndarray, env_ids: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) commands (v [m/s], w [rad/s]) that track base-frame plans (N, K, 3).

        ``env_ids`` (N,) selects which envs' warm starts to use (default: all, in order).
        """
        trajs = np.asarray(trajs, np.float64)
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, np.int64)
        if trajs.ndim != 3 or trajs.shape[0] != len(ids) or trajs.shape[2] < 2 or not np.isfinite(trajs).all():
            raise InputError(f"MPCTracker.track: trajectories must be finite ({len(ids)}, K, 3), got {trajs.shape}")
        ref = reference_points(trajs, self.cfg)
        u0 = None
        if self.cfg.warm_start:
            prev = self._u[ids]
            u0 = np.concatenate([prev[:, 1:], prev[:, -1:]], 1)
        u = self.solve(ref, u0)
        self._u[ids] = u
        self.last_solution = u
        return u[:, self.cfg.apply_index].copy()


def turn_in_place(plan: np.ndarray, steps: int, dt: float, cfg: MPCConfig | None = None) -> tuple[float, float]:
    """How the tracker turns a base held in place toward one plan: a probe of its response.

    plan: (K, 3) float base-frame waypoints (x, y [m], yaw [rad]) of the standing base. The base
    turns by the commanded w for ``steps`` control steps of ``dt`` [s] while its position is held
    (what a diff-drive base pressed against a wall can do); every step the plan is re-expressed
    in the turned base frame. Returns (turned yaw [rad], mean commanded v [m/s]).
    """
    plan = np.asarray(plan, np.float64)
    trk, yaw, v_sum = MPCTracker(1, cfg), 0.0, 0.0
    for _ in range(steps):
        c, s = np.cos(yaw), np.sin(yaw)
        xy = plan[:, :2] @ np.array([[c, -s], [s, c]])
        v, w = trk.track(np.concatenate([xy, plan[:, 2:] - yaw], 1)[None])[0]
        yaw, v_sum = yaw + w * dt, v_sum + v
    return float(yaw), float(v_sum / max(steps, 1))
