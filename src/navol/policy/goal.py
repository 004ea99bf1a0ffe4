"""Goal encoders: point, image, pixel and no goal -> one goal token (N, d).

Each encoder has two halves so the training loop can store small tensors:
``features(...)`` (frozen, computed at observation time) and ``embed(features)``
(trainable). Inputs and features per goal type:

* ``"point"``: features = the goal (N, 2) float32 (x, y) [m], base frame;
  embed clips it (NavDP: |x|, |y| <= 10 m, optionally x >= 0), appends a
  constant third input and applies ``point_encoder`` Linear(3 -> d) (NavDP).
* ``"image"``: a ViT/CNN over [goal image, current image] (6 channels, /255),
  mean over patches -> features (N, C); embed = ``project_layer`` (NavDP's
  ``image_encoder``).
* ``"pixel"``: same over [pixel mask, current image] (4 channels) (NavDP's
  ``pixel_encoder``).
* ``"none"``: features (N, 0); embed returns zeros (NavDP's "no goal").
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from navol.config import check_range
from navol.policy.encoder import EncoderConfig, build_encoder

__all__ = ["GOAL_TYPES", "PointGoalConfig", "PointGoalEncoder", "ImageGoalEncoder", "NoGoalEncoder"]

GOAL_TYPES = ("point", "image", "pixel", "none")


@dataclass(frozen=True)
class PointGoalConfig:
    """How a point goal enters NavDP's Linear(3 -> d) point encoder."""

    clip: float = 10.0  # |x|, |y| clipped to this [m] (NavDP: 10)
    forward_only: bool = False  # clip x to >= 0 as NavDP's agent does
    third_input: float = 0.0  # constant third input (NavOL's env: 0; NavDP's server: 1)

    def __post_init__(self) -> None:
        check_range(self, "clip", 0.0, lo_open=True)


class PointGoalEncoder(nn.Module):
    """(N, 2) point goal [m] -> (N, d) token via ``point_encoder``."""

    def __init__(self, d_model: int, cfg: PointGoalConfig):
        super().__init__()
        self.cfg = cfg
        self.point_encoder = nn.Linear(3, d_model)

    def features(self, goal: torch.Tensor) -> torch.Tensor:
        return goal

    def embed(self, feats: torch.Tensor) -> torch.Tensor:
        c = self.cfg
        g = feats.clamp(-c.clip, c.clip)
        if c.forward_only:
            g = torch.stack([g[:, 0].clamp(min=0.0), g[:, 1]], dim=1)
        g = torch.cat([g, g.new_full((g.shape[0], 1), c.third_input)], dim=1)
        return self.point_encoder(g)


class ImageGoalEncoder(nn.Module):
    """Goal image (or pixel mask) + current image -> pooled backbone features -> token.

    ``backbone`` is frozen (no grad in :meth:`features`); ``project_layer`` trains.
    """

    def __init__(self, in_channels: int, d_model: int, enc: EncoderConfig):
        super().__init__()
        self.backbone = build_encoder(in_channels, enc)
        self.project_layer = nn.Linear(enc.width, d_model)
        self.backbone.requires_grad_(False)

    @torch.no_grad()
    def features(self, x: torch.Tensor) -> torch.Tensor:
        """x: (N, C, S, S) float32 stacked [goal, current image] -> (N, width)."""
        return self.backbone(x).mean(dim=1)

    def embed(self, feats: torch.Tensor) -> torch.Tensor:
        return self.project_layer(feats)


class NoGoalEncoder(nn.Module):
    """No goal: a zero token (NavDP's ``nogoal_embed``)."""

    def __init__(self, d_model: int):
        super().__init__()
        self.d_model = d_model

    def features(self, n: int, device: torch.device) -> torch.Tensor:
        return torch.zeros(n, 0, device=device)

    def embed(self, feats: torch.Tensor) -> torch.Tensor:
        return feats.new_zeros(feats.shape[0], self.d_model)
