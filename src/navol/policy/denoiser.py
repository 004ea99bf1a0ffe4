"""The transformer denoiser and the critic that shares its weights (NavDP's design).

Conditioning sequence: ``[time, goal × goal_slots, visual tokens]`` plus
learned positions. Action tokens (the network target: per-step deltas × 4,
see :mod:`navol.policy.trajectory`) go through ``input_embed`` plus learned
positions, then ``num_layers`` pre-norm decoder layers with causal
self-attention and cross-attention to the conditioning, a final LayerNorm and
``action_head`` predicting the DDPM noise ε.

The critic runs the same layers without the causal mask, with the time and
goal slots masked out of the cross-attention (so it cannot see the goal),
mean-pools and applies ``critic_head``.

Speed: the conditioning's keys/values of every layer are computed once per
observation (:meth:`Denoiser.condition`) and shared by every sample and every
denoising step; only the time slot is rewritten per step
(:meth:`Denoiser.set_time`). Parameter names follow NavDP's ``NavDP_Policy``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from navol.config import check_range
from navol.policy.attention import KV, DecoderLayer, sinusoidal_embedding

__all__ = ["Denoiser", "DenoiserConfig", "ConditionCache", "PositionalEmbedding"]


@dataclass(frozen=True)
class DenoiserConfig:
    """Shape of the denoiser/critic transformer (its width is NavPolicyConfig.d_model)."""

    num_layers: int = 4  # decoder layers (NavDP: 16)
    num_heads: int = 4  # attention heads (NavDP: 8)
    dim_ff: int = 256  # feed-forward width (NavDP: 1536)
    goal_slots: int = 1  # copies of the goal token in the conditioning (NavDP: 3)
    waypoints_per_token: int = 2  # waypoints packed in one action token (NavDP: 1)
    dropout: float = 0.0  # dropout in the decoder layers while training (NavDP: 0.1)

    def __post_init__(self) -> None:
        check_range(self, "num_layers", 1, 64)
        check_range(self, "num_heads", 1, 64)
        check_range(self, "dim_ff", 1)
        check_range(self, "goal_slots", 1, 8)
        check_range(self, "waypoints_per_token", 1, 24)
        check_range(self, "dropout", 0.0, 1.0, hi_open=True)


class PositionalEmbedding(nn.Module):
    """Learned positions (NavDP's LearnablePositionalEncoding: ``position_embedding`` Embedding)."""

    def __init__(self, dim: int, max_len: int):
        super().__init__()
        self.position_embedding = nn.Embedding(max_len, dim)

    def forward(self, length: int) -> torch.Tensor:
        """(length, dim) float32 embeddings of positions 0..length-1."""
        return self.position_embedding.weight[:length]


@dataclass
class ConditionCache:
    """Per-layer keys/values of the conditioning of N environments.

    kv: one (k, v) per layer, each (N, heads, 1 + G + T, d_head); slot 0 is
    the time token, slots 1..G the goal, the rest the visual tokens.
    critic_start: first slot the critic attends to (1 + G).
    """

    kv: list[KV]
    critic_start: int

    @property
    def num_envs(self) -> int:
        return self.kv[0][0].shape[0]

    def critic_kv(self) -> list[KV]:
        """Keys/values of the visual tokens only (time and goal masked)."""
        c = self.critic_start
        return [(k[:, :, c:], v[:, :, c:]) for k, v in self.kv]


class Denoiser(nn.Module):
    """ε-prediction transformer over action tokens plus the weight-sharing critic.

    d_model: token width; num_layers/num_heads/dim_ff: decoder shape;
    num_tokens: visual tokens T; goal_slots: G copies of the goal token;
    horizon: waypoints K; waypoints_per_token: waypoints packed in one action token.
    """

    def __init__(self, d_model: int, num_layers: int, num_heads: int, dim_ff: int, num_tokens: int,
                 goal_slots: int, horizon: int, waypoints_per_token: int = 1, dropout: float = 0.0):
        super().__init__()
        if horizon % waypoints_per_token:
            raise ValueError(f"horizon {horizon} not divisible by waypoints_per_token {waypoints_per_token}")
        self.d_model, self.goal_slots, self.horizon = d_model, goal_slots, horizon
        self.wpt = waypoints_per_token
        self.num_action_tokens = horizon // waypoints_per_token
        self.num_cond = 1 + goal_slots + num_tokens
        self.input_embed = nn.Linear(3 * self.wpt, d_model)
        self.cond_pos_embed = PositionalEmbedding(d_model, self.num_cond)
        self.out_pos_embed = PositionalEmbedding(d_model, self.num_action_tokens)
        self.decoder = nn.Module()
        self.decoder.layers = nn.ModuleList(
            DecoderLayer(d_model, num_heads, dim_ff, dropout) for _ in range(num_layers))
        self.layernorm = nn.LayerNorm(d_model)
        self.action_head = nn.Linear(d_model, 3 * self.wpt)
        self.critic_head = nn.Linear(d_model, 1)

    # -- conditioning -------------------------------------------------------------------------
    def condition(self, tokens: torch.Tensor, goal_token: torch.Tensor,
                  t: torch.Tensor | None = None) -> ConditionCache:
        """Keys/values of ``[time, goal × G, tokens]`` for every layer.

        tokens: (N, T, d) visual tokens; goal_token: (N, d) (zeros for no goal), copied
        into every goal slot, or (N, G, d) one token per slot (NavDP's mixed goals);
        t: (N,) integer diffusion steps for training (one per row), or None at
        inference (then call :meth:`set_time` before each step).
        """
        n = tokens.shape[0]
        time = (sinusoidal_embedding(t, self.d_model) if t is not None
                else tokens.new_zeros(n, self.d_model))
        if goal_token.ndim == 3:
            if goal_token.shape[1] != self.goal_slots:
                raise ValueError(f"goal_token: {goal_token.shape[1]} slot tokens for {self.goal_slots} goal slots")
            goal = goal_token
        else:
            goal = goal_token[:, None, :].expand(n, self.goal_slots, self.d_model)
        cond = torch.cat([time[:, None, :], goal, tokens], dim=1)
        cond = cond + self.cond_pos_embed(cond.shape[1])[None]
        kv = [layer.memory_kv(cond) for layer in self.decoder.layers]
        return ConditionCache(kv, 1 + self.goal_slots)

    def set_time(self, cache: ConditionCache, t: int) -> None:
        """Write the time token of diffusion step ``t`` into slot 0 of every layer (in place)."""
        emb = sinusoidal_embedding(torch.tensor([t], device=cache.kv[0][0].device), self.d_model)
        emb = emb + self.cond_pos_embed(1)
        for layer, (k, v) in zip(self.decoder.layers, cache.kv):
            kt, vt = layer.memory_kv(emb[None])  # (1, heads, 1, d_head)
            k[:, :, :1] = kt
            v[:, :, :1] = vt

    # -- heads --------------------------------------------------------------------------------
    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        x = x.reshape(b, self.num_action_tokens, 3 * self.wpt)
        return self.input_embed(x) + self.out_pos_embed(self.num_action_tokens)[None]

    def predict_noise(self, x: torch.Tensor, cache: ConditionCache) -> torch.Tensor:
        """ε prediction. x: (N·S, K, 3) noisy targets, rows grouped by environment
        (the S samples of env i are rows i·S..i·S+S-1). Returns (N·S, K, 3)."""
        h = self._embed(x)
        for layer, kv in zip(self.decoder.layers, cache.kv):
            h = layer(h, kv, causal=True)
        out = self.action_head(self.layernorm(h))
        return out.reshape(x.shape[0], self.horizon, 3)

    def predict_value(self, x: torch.Tensor, cache: ConditionCache) -> torch.Tensor:
        """Critic value of targets x: (N·S, K, 3) (rows grouped by env) -> (N·S,)."""
        h = self._embed(x)
        for layer, kv in zip(self.decoder.layers, cache.critic_kv()):
            h = layer(h, kv, causal=False)
        return self.critic_head(self.layernorm(h).mean(dim=1))[:, 0]
