"""The execution mixer: whose trajectory each env executes, the policy's (prob. rho) or the expert's.

``mode = "episode"`` draws once per env per episode (NavOL's code);
``mode = "step"`` draws afresh at every step (the paper's text). rho = 1 means
the policy always drives (pure on-policy DAgger), rho = 0 means the expert
always drives (behaviour cloning on expert states).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ExecutionMixer", "mix_trajectories"]


class ExecutionMixer:
    """Per-env Bernoulli(rho) choice of the policy as the executing agent.

    rng: the only source of randomness (its state is checkpointed by the loop).
    """

    def __init__(self, rho: float, mode: str, num_envs: int, rng: np.random.Generator):
        if mode not in ("episode", "step"):
            raise ValueError(f"ExecutionMixer: mode must be 'episode' or 'step', got {mode!r}")
        self.rho, self.mode, self.num_envs, self.rng = float(rho), mode, int(num_envs), rng
        self.use_policy = self._draw(self.num_envs)

    def _draw(self, n: int) -> np.ndarray:
        if self.rho >= 1.0:
            return np.ones(n, dtype=bool)
        if self.rho <= 0.0:
            return np.zeros(n, dtype=bool)
        return self.rng.random(n) < self.rho

    def choose(self) -> np.ndarray:
        """(N,) bool: True where the policy's trajectory is executed at this step."""
        if self.mode == "step":
            self.use_policy = self._draw(self.num_envs)
        return self.use_policy.copy()

    def episodes_started(self, env_ids: np.ndarray) -> None:
        """Redraw the choice for envs whose new episode starts (episode mode)."""
        env_ids = np.asarray(env_ids, dtype=np.int64)
        if self.mode == "episode" and env_ids.size:
            self.use_policy[env_ids] = self._draw(env_ids.size)


def mix_trajectories(policy_traj, expert_traj, use_policy, expert_valid):
    """Executed trajectories (N, K, 3) and the executed-by-expert flags (N,) bool.

    policy_traj, expert_traj: (N, K, 3) torch float32, base frame; use_policy,
    expert_valid: (N,) torch bool. Where the expert's label is invalid (no path)
    the policy's trajectory is executed whatever the draw, since there is no
    expert trajectory to execute.
    """
    by_expert = (~use_policy) & expert_valid
    executed = policy_traj.clone()
    executed[by_expert] = expert_traj[by_expert]
    return executed, by_expert
