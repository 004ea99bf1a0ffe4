"""Named policy presets.

* ``cpu-small`` (default): 64 px letterboxed input, strided-CNN RGB/depth
  encoders (16 px patches -> 4 × 4 tokens per image), the current RGB frame as
  the memory, the grid compressor (every patch token of RGB and depth, 32 of
  width 128, handed on), a 4-layer 128-wide denoiser with two waypoints per
  action token, 10 DDPM steps, 8 samples ranked by the critic.
* ``paper``: NavDP's network: 224 px, ViT-S/14 RGB and depth encoders
  (transformers' Dinov2Model), RGB ImageNet-normalised, depth in metres
  within [0.1, 5] m, memory 8, 2-layer compressor (d 384, 8 heads, FF 2048,
  post-norm ReLU) with 128 queries, 16-layer d 384 8-head FF 1536 pre-norm
  GELU denoiser with 3 goal slots, point/image/pixel/no-goal encoders,
  10 DDPM steps, 16 samples.
* ``paper-16``: ``paper`` with NavOL's 16 fused tokens.
"""

from __future__ import annotations

from dataclasses import replace

from navol.errors import ConfigError
from navol.policy.compressor import CompressorConfig
from navol.policy.denoiser import DenoiserConfig
from navol.policy.encoder import EncoderConfig
from navol.policy.goal import PointGoalConfig
from navol.policy.policy import InferenceConfig, LossConfig, NavPolicyConfig
from navol.policy.preprocess import PreprocessConfig
from navol.policy.trajectory import NAVDP_TARGET

__all__ = ["PRESETS", "policy_config"]

_CPU_SMALL = NavPolicyConfig()

_VIT_S = EncoderConfig(kind="dinov2", width=384, patch=14, vit_layers=12, vit_heads=6, vit_mlp_ratio=4,
                       vit_pretrain_size=518)

_PAPER = replace(
    _CPU_SMALL,
    name="paper",
    d_model=384,
    memory_size=8,
    goal_types=("point", "image", "pixel", "none"),
    preprocess=PreprocessConfig(image_size=224, depth_min=0.1, depth_max=5.0, depth_scale=1.0),
    rgb_encoder=_VIT_S,
    depth_encoder=_VIT_S,
    goal_encoder=_VIT_S,
    compressor=CompressorConfig(num_queries=128, num_layers=2, num_heads=8, dim_ff=2048, dropout=0.1),
    denoiser=DenoiserConfig(num_layers=16, num_heads=8, dim_ff=1536, goal_slots=3, waypoints_per_token=1,
                            dropout=0.1),
    point_goal=PointGoalConfig(clip=10.0, forward_only=True, third_input=0.0),
    inference=InferenceConfig(num_samples=16, sampler="ddpm", steps=10, stop_rule="turn"),
    target=NAVDP_TARGET,
    loss=LossConfig(near_waypoints=0, near_weight=1.0),
)

_PAPER_16 = replace(_PAPER, name="paper-16", compressor=replace(_PAPER.compressor, num_queries=16))

PRESETS: dict[str, NavPolicyConfig] = {"cpu-small": _CPU_SMALL, "paper": _PAPER, "paper-16": _PAPER_16}


def policy_config(name: str = "cpu-small") -> NavPolicyConfig:
    """The preset config ``name`` (one of :data:`PRESETS`)."""
    if name not in PRESETS:
        raise ConfigError(f"preset: must be one of {tuple(PRESETS)}, got {name!r}")
    return PRESETS[name]
