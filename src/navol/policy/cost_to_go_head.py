"""The cost-to-go head: the expert's cost-to-go probes read out of the visual tokens and the goal token.

An auxiliary training target (:mod:`navol.nav.cost_to_go`): a policy built with
``NavPolicyConfig.aux_ctg.num_bearings`` > 0 learns to predict, from what it sees and where the
goal is, how much closer to the goal a 1 m straight move in each of B directions brings it. It
trains the encoders and the goal encoder; sampling never reads it.

Each visual token is first projected to a few features (its grid position is kept by the order of
the flattened result), then a two-layer MLP reads them beside the goal token — the probes depend on
both, so the read-out is not linear (the clearance-ray head's is).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["CostToGoHead"]


class CostToGoHead(nn.Module):
    """(N, T, d) visual tokens + (N, d) goal token -> (N, B) probes in [−1, 1] (tanh)."""

    def __init__(self, num_tokens: int, d_model: int, num_bearings: int, token_features: int = 16):
        super().__init__()
        self.token_proj = nn.Linear(d_model, token_features)
        self.mlp = nn.Sequential(nn.Linear(num_tokens * token_features + d_model, 2 * d_model), nn.GELU(),
                                 nn.Linear(2 * d_model, num_bearings))

    def forward(self, tokens: torch.Tensor, goal_token: torch.Tensor) -> torch.Tensor:
        z = nn.functional.gelu(self.token_proj(tokens)).flatten(1)
        return torch.tanh(self.mlp(torch.cat([z, goal_token], dim=1)))
