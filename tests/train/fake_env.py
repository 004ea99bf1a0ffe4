"""A small kinematic env with NavEnv's interface, for unit tests of the training loop's bookkeeping.

Robots move in an open plane towards point goals; the "expert" label of a
state is the straight line to the goal in the robot's base frame (24
waypoints, 0.25 m apart, padded with the goal). Because labels are a pure
function of the pose, a test can recompute the label of the exact state an
observation was taken in. Executing a trajectory moves the robot to its
``advance``-th waypoint. The real env is navol.sim.NavEnv; this double only
stands in where the tests check the loop's data flow (which step a label
belongs to, who executed what), not navigation.
"""

from __future__ import annotations

import numpy as np

from navol.geometry import NUM_WAYPOINTS as K


def straight_label(poses: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N, K, 3) straight-line waypoints to the goal, base frame, spacing 0.25 m, padded at the goal."""
    d = goals - poses[:, :2]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    gb = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)
    dist = np.linalg.norm(gb, axis=1, keepdims=True)
    u = gb / np.maximum(dist, 1e-9)
    arc = np.minimum(np.arange(1, K + 1)[None] * 0.25, dist)
    xy = u[:, None] * arc[..., None]
    yaw = np.broadcast_to(np.arctan2(u[:, 1], u[:, 0])[:, None], (len(poses), K))
    return np.concatenate([xy, yaw[..., None]], -1).astype(np.float32)


class PointEnv:
    def __init__(self, num_envs: int, size: int = 32, max_steps: int = 12, advance: int = 1, invalid_every: int = 0):
        self.num_envs, self.size, self.max_steps, self.advance = num_envs, size, max_steps, advance
        self.invalid_every = invalid_every
        self.executed: list[np.ndarray] = []
        self.pose_log: list[np.ndarray] = []
        self.goal_log: list[np.ndarray] = []
        self.rng = None

    def _new(self, ids):
        k = len(ids)
        self.poses[ids] = np.c_[self.rng.uniform(-2, 2, (k, 2)), self.rng.uniform(-np.pi, np.pi, k)]
        self.goals[ids] = self.poses[ids, :2] + self.rng.uniform(-3, 3, (k, 2))
        self.t[ids] = 0
        self.start_dist[ids] = np.linalg.norm(self.goals[ids] - self.poses[ids, :2], axis=1)
        self.travelled[ids] = 0

    def _obs_info(self):
        n = self.num_envs
        d = self.goals - self.poses[:, :2]
        c, s = np.cos(self.poses[:, 2]), np.sin(self.poses[:, 2])
        goal = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1).astype(np.float32)
        shade = ((self.poses[:, 0] * 40) % 255).astype(np.uint8)
        rgb = np.broadcast_to(shade[:, None, None, None], (n, self.size, self.size, 3)).copy()
        depth = np.full((n, self.size, self.size), 2.0, np.float32)
        valid = np.ones(n, bool)
        if self.invalid_every:
            valid[:: self.invalid_every] = False
        wp = straight_label(self.poses, self.goals)
        wp[~valid] = 0
        self.pose_log.append(self.poses.copy())
        self.goal_log.append(self.goals.copy())
        info = {"expert": {"waypoints": wp, "valid": valid, "safety": np.where(valid, -0.1, np.nan).astype(np.float32)}}
        return {"rgb": rgb, "depth": depth, "goal": goal}, info

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)
        n = self.num_envs
        self.poses, self.goals = np.zeros((n, 3)), np.zeros((n, 2))
        self.t, self.start_dist, self.travelled = np.zeros(n, int), np.zeros(n), np.zeros(n)
        self._new(np.arange(n))
        return self._obs_info()

    def step(self, trajectories):
        traj = np.asarray(trajectories, np.float64)
        self.executed.append(traj.astype(np.float32).copy())
        wp = traj[:, self.advance - 1]
        c, s = np.cos(self.poses[:, 2]), np.sin(self.poses[:, 2])
        self.poses[:, 0] += c * wp[:, 0] - s * wp[:, 1]
        self.poses[:, 1] += s * wp[:, 0] + c * wp[:, 1]
        self.poses[:, 2] = np.angle(np.exp(1j * (self.poses[:, 2] + wp[:, 2])))
        self.travelled += np.linalg.norm(wp[:, :2], axis=1)
        self.t += 1
        dist = np.linalg.norm(self.goals - self.poses[:, :2], axis=1)
        terminated = dist < 0.3
        truncated = (self.t >= self.max_steps) & ~terminated
        done = terminated | truncated
        success = terminated.astype(np.float32)
        spl = success * self.start_dist / np.maximum(self.start_dist, self.travelled)
        episode = {"success": success, "spl": spl, "collisions": np.zeros(self.num_envs),
                   "reason": np.where(terminated, "arrive", np.where(truncated, "timeout", ""))}
        if done.any():
            self._new(np.nonzero(done)[0])
        obs, info = self._obs_info()
        info["episode"] = episode
        info["collided"] = np.zeros(self.num_envs, bool)
        return obs, np.zeros(self.num_envs, np.float32), terminated, truncated, info
