"""The token compressor: learned queries attend to the RGB memory and depth patch tokens.

NavDP's design: the patch tokens of ``M`` past RGB frames (oldest first, the
current frame last) and of the current depth image are concatenated, given
learned positions (``former_pe``), and a small transformer decoder
(``former_net``, torch's post-norm ReLU layers) lets ``num_queries`` learned
queries (``former_query``) read them; ``project_layer`` maps the result to the
denoiser width. Parameter names follow NavDP's ``NavDP_RGBD_Backbone``.

``kind = "grid"`` (the cpu-small preset) skips the learned queries: every patch
token of the memory and the depth image, plus its learned position, is projected
to the denoiser width and handed on as it is (T = (M + 1) × P tokens). Measured
on a cpu-small prior (docs/policy_results.md): with the 1-layer learned-query
compressor trained from scratch, the 16 fused tokens varied 18× less across
observations (std 0.029) than across token slots (0.52) — near-uniform attention
over the patches averaged the image away, the denoiser saw the same tokens for
every observation and could not even fit 512 training labels (first-metre error
0.38 m, no better than always driving straight ahead). NavDP's queries read
pretrained ViT features; from scratch on a CPU, the grid keeps the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from navol.config import check_choice, check_range
from navol.policy.denoiser import PositionalEmbedding

__all__ = ["CompressorConfig", "Compressor"]


@dataclass(frozen=True)
class CompressorConfig:
    """Shape of the compressor (its input width is the encoders' width)."""

    kind: str = "queries"  # "queries" (NavDP: learned queries read the patches) or "grid" (patch tokens as they are)
    num_queries: int = 16  # fused output tokens T of kind "queries" (NavDP: 128 = memory 8 × 16; NavOL: 16)
    num_layers: int = 1  # decoder layers (NavDP: 2)
    num_heads: int = 4  # attention heads (NavDP: 8)
    dim_ff: int = 256  # feed-forward width (NavDP: torch default 2048)
    dropout: float = 0.0  # dropout while training (NavDP: torch default 0.1)

    def __post_init__(self) -> None:
        check_choice(self, "kind", ("queries", "grid"))
        check_range(self, "num_queries", 1)
        check_range(self, "num_layers", 1)
        check_range(self, "num_heads", 1)
        check_range(self, "dim_ff", 1)
        check_range(self, "dropout", 0.0, 1.0, hi_open=True)


class Compressor(nn.Module):
    """(N, M, P, C) RGB memory tokens + (N, P, C) depth tokens -> (N, T, d) fused tokens."""

    def __init__(self, width: int, d_model: int, num_patches: int, memory_size: int, cfg: CompressorConfig):
        super().__init__()
        self.width, self.kind = width, cfg.kind
        self.num_patches, self.memory_size = num_patches, memory_size
        self.former_pe = PositionalEmbedding(width, (memory_size + 1) * num_patches)
        if cfg.kind == "queries":
            self.former_query = PositionalEmbedding(width, cfg.num_queries)
            layer = nn.TransformerDecoderLayer(width, cfg.num_heads, cfg.dim_ff, cfg.dropout, batch_first=True)
            self.former_net = nn.TransformerDecoder(layer, cfg.num_layers)
        self.project_layer = nn.Linear(width, d_model)
        self.num_queries = cfg.num_queries if cfg.kind == "queries" else (memory_size + 1) * num_patches

    def forward(self, rgb_tokens: torch.Tensor, depth_tokens: torch.Tensor) -> torch.Tensor:
        """rgb_tokens: (N, M, P, C) oldest frame first; depth_tokens: (N, P, C) -> (N, T, d)."""
        n = rgb_tokens.shape[0]
        mem = torch.cat([rgb_tokens.reshape(n, -1, self.width), depth_tokens], dim=1)
        mem = mem + self.former_pe(mem.shape[1])[None]
        if self.kind == "grid":
            return self.project_layer(mem)
        query = self.former_query(self.num_queries)[None].expand(n, -1, -1)
        return self.project_layer(self.former_net(query, mem))
