"""Test doubles for the training tests: a tiny deterministic policy with NavPolicy's loss signature.

It stands in for ``navol.policy.NavPolicy`` only in unit tests of the storage,
learner and distributed code, where a deterministic loss (no diffusion noise)
makes a 1-process and a 2-process update comparable exactly.
"""

from __future__ import annotations

import torch
from torch import nn


class LinearPolicy(nn.Module):
    """Linear actor (tokens, goal -> waypoints) and critic (tokens, waypoints -> safety)."""

    def __init__(self, token_dim: int = 8, horizon: int = 4, seed: int = 0):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        self.horizon = horizon
        self.actor = nn.Linear(token_dim + 3, horizon * 3)
        self.critic_head = nn.Linear(token_dim + horizon * 3, 1)
        with torch.no_grad():
            for p in self.parameters():
                p.copy_(torch.randn(p.shape, generator=g) * 0.1)

    def loss(self, tokens, goal, expert, safety, valid, critic_trajs=None):
        x = torch.cat([tokens.flatten(1), goal], dim=1)
        pred = self.actor(x).view(-1, self.horizon, 3)
        w = valid.float()
        per = ((pred - expert) ** 2).mean(dim=(1, 2))
        actor = (per * w).sum() / w.sum().clamp(min=1.0)
        trajs = expert if critic_trajs is None else critic_trajs
        v = self.critic_head(torch.cat([tokens.flatten(1), trajs.flatten(1)], dim=1)).squeeze(1)
        critic = (((v - safety) ** 2) * w).sum() / w.sum().clamp(min=1.0)
        return {"actor": actor, "critic": critic, "loss": actor + 0.1 * critic}


def fixed_data(n: int, token_dim: int = 8, horizon: int = 4, seed: int = 1):
    """n fixed samples: tokens (n, token_dim), goal (n, 3), expert (n, K, 3), safety (n,), valid (n,)."""
    g = torch.Generator().manual_seed(seed)
    tokens = torch.randn(n, token_dim, generator=g)
    goal = torch.randn(n, 3, generator=g)
    expert = torch.randn(n, horizon, 3, generator=g)
    safety = torch.randn(n, generator=g)
    valid = torch.ones(n, dtype=torch.bool)
    return tokens, goal, expert, safety, valid
