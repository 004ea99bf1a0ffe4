"""Multi-head attention and a pre-norm decoder layer with cacheable cross-attention K/V.

The parameters carry the names of ``torch.nn.MultiheadAttention`` /
``torch.nn.TransformerDecoderLayer`` (``self_attn.in_proj_weight``,
``multihead_attn.out_proj``, ``linear1``, ``norm1`` ...), so NavDP's decoder
weights load one-to-one. Unlike the torch modules, the key/value projection of
the cross-attention memory is a separate step: the denoiser computes it once
per observation and reuses it for every sample and denoising step, and all
``S`` samples of one environment attend to that environment's keys in one
call (queries of shape (N, heads, S·L, d_head)).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["Attention", "DecoderLayer", "KV"]

KV = tuple[torch.Tensor, torch.Tensor]


class Attention(nn.Module):
    """Multi-head attention with ``nn.MultiheadAttention``'s parameter layout.

    in_proj_weight: (3·d, d) stacked q, k, v projections; in_proj_bias: (3·d,);
    out_proj: Linear(d, d). Tensors are batch-first: (B, L, d).
    """

    def __init__(self, d_model: int, num_heads: int, dropout: float = 0.0):
        super().__init__()
        if d_model % num_heads:
            raise ValueError(f"d_model {d_model} not divisible by num_heads {num_heads}")
        self.d_model, self.num_heads = d_model, num_heads
        self.head_dim = d_model // num_heads
        self.dropout = dropout
        self.in_proj_weight = nn.Parameter(torch.empty(3 * d_model, d_model))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * d_model))
        self.out_proj = nn.Linear(d_model, d_model)
        nn.init.xavier_uniform_(self.in_proj_weight)
        nn.init.zeros_(self.out_proj.bias)

    def _heads(self, x: torch.Tensor) -> torch.Tensor:
        b, n, _ = x.shape
        return x.view(b, n, self.num_heads, self.head_dim).transpose(1, 2)

    def project_q(self, x: torch.Tensor) -> torch.Tensor:
        """(B, L, d) -> queries (B, heads, L, d_head)."""
        d = self.d_model
        return self._heads(F.linear(x, self.in_proj_weight[:d], self.in_proj_bias[:d]))

    def project_kv(self, mem: torch.Tensor) -> KV:
        """(B, M, d) memory -> keys, values, each (B, heads, M, d_head)."""
        d = self.d_model
        kv = F.linear(mem, self.in_proj_weight[d:], self.in_proj_bias[d:])
        k, v = kv.split(d, dim=-1)
        return self._heads(k), self._heads(v)

    def attend(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, causal: bool = False) -> torch.Tensor:
        """Scaled dot-product attention and output projection: -> (B, L, d)."""
        p = self.dropout if self.training else 0.0
        out = F.scaled_dot_product_attention(q, k, v, dropout_p=p, is_causal=causal)
        b, h, n, dh = out.shape
        return self.out_proj(out.transpose(1, 2).reshape(b, n, h * dh))

    def self_attention(self, x: torch.Tensor, causal: bool = False) -> torch.Tensor:
        """Self-attention of x (B, L, d) (causal: position i sees positions <= i)."""
        qkv = F.linear(x, self.in_proj_weight, self.in_proj_bias)
        q, k, v = (self._heads(t) for t in qkv.split(self.d_model, dim=-1))
        return self.attend(q, k, v, causal)

    def cross_attention(self, x: torch.Tensor, kv: KV) -> torch.Tensor:
        """Cross-attention of x (N·S, L, d) to cached keys/values (N, heads, M, d_head).

        The S rows of each environment share its keys: they are folded into
        the query length, so no memory is repeated per sample.
        """
        k, v = kv
        n = k.shape[0]
        b, length, d = x.shape
        s = b // n
        q = self.project_q(x.reshape(n, s * length, d))
        out = self.attend(q, k, v)
        return out.reshape(b, length, d)


class DecoderLayer(nn.Module):
    """Pre-norm transformer decoder layer (self-attn, cross-attn, GELU feed-forward).

    Same parameter names and maths as ``nn.TransformerDecoderLayer(norm_first=True,
    activation="gelu", batch_first=True)``; the cross-attention memory arrives as
    precomputed keys/values (see :meth:`memory_kv`).
    """

    def __init__(self, d_model: int, num_heads: int, dim_ff: int, dropout: float = 0.0):
        super().__init__()
        self.self_attn = Attention(d_model, num_heads, dropout)
        self.multihead_attn = Attention(d_model, num_heads, dropout)
        self.linear1 = nn.Linear(d_model, dim_ff)
        self.linear2 = nn.Linear(dim_ff, d_model)
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def memory_kv(self, mem: torch.Tensor) -> KV:
        """Keys/values of the cross-attention memory (N, M, d) -> 2 × (N, heads, M, d_head)."""
        return self.multihead_attn.project_kv(mem)

    def forward(self, x: torch.Tensor, kv: KV, causal: bool) -> torch.Tensor:
        """x: (N·S, L, d); kv: cached memory keys/values of the N environments."""
        x = x + self.drop(self.self_attn.self_attention(self.norm1(x), causal))
        x = x + self.drop(self.multihead_attn.cross_attention(self.norm2(x), kv))
        h = self.linear2(self.drop(F.gelu(self.linear1(self.norm3(x)))))
        return x + self.drop(h)


def sinusoidal_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """NavDP's sinusoidal time embedding: t (B,) -> (B, dim) [sin | cos] float32."""
    half = dim // 2
    scale = math.log(10000) / (half - 1)
    freqs = torch.exp(torch.arange(half, device=t.device, dtype=torch.float32) * -scale)
    arg = t.float()[:, None] * freqs[None, :]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)
