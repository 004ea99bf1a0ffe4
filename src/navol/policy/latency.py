"""Latency of the policy's stages on synthetic observations (for ``navol policy bench``).

Times are wall-clock medians over ``repeats`` runs, in seconds, on the
policy's device; the CPU may be shared, so compare figures from one process.
"""

from __future__ import annotations

import statistics
import time
from typing import Callable

import numpy as np
import torch

__all__ = ["synthetic_obs", "median_time", "measure_latency", "measure_train_step"]


def synthetic_obs(num_envs: int, height: int = 96, width: int = 128, seed: int = 0) -> dict:
    """Random obs: rgb (N,H,W,3) uint8, depth (N,H,W) float32 in [0, 6) m, goal (N,2) [m]."""
    rng = np.random.default_rng(seed)
    return {"rgb": rng.integers(0, 256, (num_envs, height, width, 3), dtype=np.uint8),
            "depth": rng.uniform(0.0, 6.0, (num_envs, height, width)).astype(np.float32),
            "goal": rng.uniform(-5, 5, (num_envs, 2)).astype(np.float32)}


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 1) -> float:
    """Median wall time [s] of ``fn()`` over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@torch.no_grad()
def measure_latency(policy, num_envs: int, num_samples: int, repeats: int = 5, sampler: str | None = None,
                    steps: int | None = None, height: int = 96, width: int = 128) -> dict[str, float]:
    """Per-stage medians [s]: encode, sample (S samples), rank (critic on S), rollout (plan, 1 sample,
    no ranking) and deploy (plan, S samples + ranking), for ``num_envs`` observations."""
    policy.eval()
    obs = synthetic_obs(num_envs, height, width)
    kw = {k: v for k, v in (("sampler", sampler), ("steps", steps)) if v is not None}
    policy.reset()
    tokens = policy.encode(obs)
    goal = policy.goal_features(obs)
    trajs = policy.sample(tokens, goal, num_samples, **kw)
    out = {
        "encode": median_time(lambda: policy.encode(obs), repeats),
        "sample": median_time(lambda: policy.sample(tokens, goal, num_samples, **kw), repeats),
        "rank": median_time(lambda: policy.critic(tokens, trajs), repeats),
        "rollout": median_time(lambda: policy.plan(obs, rank=False, **kw), repeats),
        "deploy": median_time(lambda: policy.plan(obs, num_samples=num_samples, rank=True, **kw), repeats),
    }
    policy.reset()
    return out


def measure_train_step(policy, batch: int, repeats: int = 5) -> float:
    """Training samples/s of loss + backward + Adam step on cached tokens (batch rows)."""
    policy.train()
    n = batch
    g = torch.Generator().manual_seed(0)
    tokens = torch.randn(n, policy.cfg.num_tokens, policy.cfg.d_model, generator=g)
    goal = torch.randn(n, 2, generator=g) * 3
    expert = torch.cumsum(torch.rand(n, policy.cfg.horizon, 3, generator=g) * 0.2, dim=1)
    safety, valid = torch.randn(n, generator=g), torch.ones(n, dtype=torch.bool)
    opt = torch.optim.Adam(policy.trainable_parameters(), lr=1e-5)

    def step():
        loss = policy.loss(tokens, goal, expert, safety, valid, generator=g)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    t = median_time(step, repeats)
    policy.eval()
    return n / t
