"""Per-environment state of a policy that lives for one episode: the sampling-noise seed and the
last executed plan.

:class:`NavPolicy` keeps one :class:`EpisodeState` beside its frame memory; ``reset(env_ids)``
clears the rows of finished episodes. Two inference options read it
(:class:`navol.policy.policy.InferenceConfig`):

* ``noise="episode"`` — every plan of an episode starts from, and denoises with, the same noise
  (the env's seed, drawn at its first plan after a reset), so consecutive plans differ only
  through the observation;
* ``consistency > 0`` — among the sampled candidates, one near the env's previous plan is
  preferred, so a plan keeps the side of an obstacle it chose a step before.
"""

from __future__ import annotations

from typing import Any

import torch

from navol.errors import InputError

__all__ = ["EpisodeState", "plan_distance"]


def plan_distance(candidates: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
    """Mean waypoint distance [m] of each candidate to the previous plan, both in the current base frame.

    candidates: (N, S, K, 3) float (x, y [m], yaw [rad]); previous: (N, K, 3) float, NaN rows where an
    env has no previous plan (their distances are 0). Returns (N, S) float32. The robot moved
    between the two plans (one control step, a few centimetres); the previous plan is not moved with
    it (observations carry no odometry), which shifts every candidate's distance alike.
    """
    d = (candidates[..., :2] - previous[:, None, :, :2]).norm(dim=-1).mean(dim=-1)
    return torch.nan_to_num(d, nan=0.0).float()


class EpisodeState:
    """Rows of per-env state: ``seeds`` (N,) int64 (-1: none yet) and ``plans`` (N, K, 3) float32 (NaN:
    none yet). The first call covering every env (``env_ids=None``) sizes it."""

    def __init__(self) -> None:
        self.seeds: torch.Tensor | None = None
        self.plans: torch.Tensor | None = None

    def rows(self, n: int, env_ids: Any, horizon: int) -> torch.Tensor:
        """Row indices (M,) int64 of an observation batch of ``n`` rows (``env_ids``: which envs; None: all)."""
        if env_ids is None and (self.seeds is None or len(self.seeds) != n):
            self.seeds = torch.full((n,), -1, dtype=torch.long)
            self.plans = torch.full((n, horizon, 3), float("nan"))
        if self.seeds is None:
            raise InputError("env_ids: the policy holds no envs yet; the first plan must cover every env")
        idx = torch.arange(n) if env_ids is None else torch.as_tensor(env_ids, dtype=torch.long).reshape(-1)
        if idx.numel() != n or (n and not 0 <= int(idx.min()) <= int(idx.max()) < len(self.seeds)):
            raise InputError(f"env_ids: {n} ids in [0, {len(self.seeds)}) expected, got {idx.tolist()}")
        return idx

    def reset(self, env_ids: Any = None) -> None:
        """Forget the listed envs (indices or bool mask); None forgets every env."""
        if env_ids is None or self.seeds is None:
            self.seeds = self.plans = None
            return
        idx = torch.as_tensor(env_ids)
        self.seeds[idx] = -1
        self.plans[idx] = float("nan")

    def generators(self, idx: torch.Tensor, num_samples: int,
                   generator: torch.Generator | None) -> list[torch.Generator]:
        """One generator per (env, sample) row, env-major, seeded from the env's episode seed (drawn from
        ``generator`` for envs that have none yet)."""
        seeds = self.seeds[idx]
        fresh = seeds < 0
        if fresh.any():
            seeds[fresh] = torch.randint(0, 2 ** 40, (int(fresh.sum()),), generator=generator)
            self.seeds[idx] = seeds
        return [torch.Generator().manual_seed(int(s) | (j << 41)) for s in seeds.tolist() for j in range(num_samples)]

    def previous(self, idx: torch.Tensor) -> torch.Tensor:
        """(M, K, 3) float32 last executed plans of the rows (NaN where none)."""
        return self.plans[idx]

    def remember(self, idx: torch.Tensor, plans: torch.Tensor) -> None:
        """Store the rows' executed plans (M, K, 3)."""
        self.plans[idx] = plans.detach().float().cpu()
