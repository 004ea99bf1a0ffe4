"""Image encoders that turn a preprocessed image into patch tokens.

Two kinds share one interface, ``forward(x (N, C, S, S) float32) -> (N, P, width)``:

* ``"conv"``: a small strided CNN (the ``cpu-small`` preset): one token per
  ``patch × patch`` cell, fast on a CPU.
* ``"dinov2"``: a ViT built with transformers' ``Dinov2Model`` from a config
  (no hub download), NavDP's ViT-S/14 in the ``paper`` preset. Weights of a
  DINOv2 or DepthAnythingV2 ViT-S can be loaded from a local file
  (:func:`load_vit_weights`); the output is the final LayerNorm's patch tokens
  (class token dropped), as DINOv2's ``get_intermediate_layers(x)[0]``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from navol.config import check, check_choice, check_range
from navol.policy.weights import check_state_dict, read_state_dict

__all__ = ["EncoderConfig", "ConvEncoder", "ViTEncoder", "build_encoder", "load_vit_weights",
           "convert_dinov2_state_dict"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EncoderConfig:
    """An image encoder: kind, width and patch size."""

    kind: str = "conv"  # "conv" (small CNN) or "dinov2" (ViT via transformers)
    width: int = 128  # token width (ViT-S: 384)
    patch: int = 8  # pixels per token side (ViT-S/14: 14)
    hidden: int = 32  # conv: channels of the first conv layer
    vit_layers: int = 12  # dinov2: transformer blocks
    vit_heads: int = 6  # dinov2: attention heads
    vit_mlp_ratio: int = 4  # dinov2: MLP width / token width
    vit_pretrain_size: int = 518  # dinov2: image size of the position table (DINOv2: 518 -> 37×37)
    weights: str = ""  # dinov2: local DINOv2 / DepthAnythingV2 weight file to load ("" = random init)

    def __post_init__(self) -> None:
        check_choice(self, "kind", ("conv", "dinov2"))
        check_range(self, "width", 1)
        check_range(self, "patch", 1)
        check_range(self, "hidden", 1)
        check_range(self, "vit_layers", 1)
        check_range(self, "vit_heads", 1)
        check(self.width % self.vit_heads == 0 or self.kind != "dinov2", "EncoderConfig", "vit_heads",
              f"must divide width {self.width}")
        if self.kind == "conv":
            check(self.patch in (2, 4, 8, 16), "EncoderConfig", "patch", "conv patch must be 2, 4, 8 or 16")


class ConvEncoder(nn.Module):
    """Strided CNN: (N, C, S, S) -> (N, (S/patch)², width) tokens (GELU, stride-2 stages)."""

    def __init__(self, in_channels: int, cfg: EncoderConfig):
        super().__init__()
        stages = cfg.patch.bit_length() - 1  # number of stride-2 convs
        layers: list[nn.Module] = []
        ch = in_channels
        for i in range(stages):
            out = cfg.width if i == stages - 1 else min(cfg.hidden * 2 ** i, cfg.width)
            layers += [nn.Conv2d(ch, out, 3, stride=2, padding=1), nn.GELU()]
            ch = out
        layers[-1] = nn.Identity()
        self.net = nn.Sequential(*layers, nn.Conv2d(ch, cfg.width, 1))
        self.norm = nn.LayerNorm(cfg.width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.net(x)  # (N, W, S/p, S/p)
        return self.norm(y.flatten(2).transpose(1, 2))


class ViTEncoder(nn.Module):
    """DINOv2-style ViT from transformers (``self.vit`` is a ``Dinov2Model``)."""

    def __init__(self, in_channels: int, cfg: EncoderConfig):
        super().__init__()
        from transformers import Dinov2Config, Dinov2Model  # heavy, optional

        conf = Dinov2Config(hidden_size=cfg.width, num_hidden_layers=cfg.vit_layers,
                            num_attention_heads=cfg.vit_heads, intermediate_size=cfg.width * cfg.vit_mlp_ratio,
                            patch_size=cfg.patch, image_size=cfg.vit_pretrain_size, num_channels=in_channels,
                            layerscale_value=1.0, hidden_act="gelu", layer_norm_eps=1e-6)
        self.vit = Dinov2Model(conf)
        if cfg.weights:
            load_vit_weights(self, cfg.weights)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.vit(pixel_values=x).last_hidden_state[:, 1:]


def build_encoder(in_channels: int, cfg: EncoderConfig) -> nn.Module:
    """The encoder of ``cfg.kind`` for ``in_channels`` input channels."""
    return ConvEncoder(in_channels, cfg) if cfg.kind == "conv" else ViTEncoder(in_channels, cfg)


def convert_dinov2_state_dict(sd: dict[str, torch.Tensor], target_keys: set[str],
                              prefix: str = "") -> dict[str, torch.Tensor]:
    """Map an original DINOv2/DepthAnythingV2 ViT state dict to transformers' Dinov2Model names.

    Original names (``cls_token``, ``pos_embed``, ``patch_embed.proj``,
    ``blocks.i.{norm1, attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2,
    ls2.gamma}``, ``norm``) become ``embeddings.*``, ``encoder.layer.i.*`` and
    ``layernorm``; the fused ``qkv`` is split into q/k/v (named as the target
    model names them: ``attention.{q,k,v}_proj`` or ``attention.attention.{query,
    key,value}``). Keys already in transformers' naming pass through.
    ``target_keys`` are the Dinov2Model's own names (without ``prefix``).
    """
    new_attn = any(".attention.q_proj." in k for k in target_keys)
    qkv_names = (("attention.q_proj", "attention.k_proj", "attention.v_proj") if new_attn else
                 ("attention.attention.query", "attention.attention.key", "attention.attention.value"))
    proj_name = "attention.o_proj" if new_attn else "attention.output.dense"
    out: dict[str, torch.Tensor] = {}
    fixed = {"cls_token": "embeddings.cls_token", "pos_embed": "embeddings.position_embeddings",
             "mask_token": "embeddings.mask_token", "patch_embed.proj.weight": "embeddings.patch_embeddings.projection.weight",
             "patch_embed.proj.bias": "embeddings.patch_embeddings.projection.bias",
             "norm.weight": "layernorm.weight", "norm.bias": "layernorm.bias"}
    block_map = {"norm1": "norm1", "norm2": "norm2", "mlp.fc1": "mlp.fc1", "mlp.fc2": "mlp.fc2",
                 "attn.proj": proj_name}
    for key, val in sd.items():
        k = key[len(prefix):] if prefix and key.startswith(prefix) else key
        if k in target_keys:
            out[k] = val
        elif k in fixed:
            out[fixed[k]] = val.reshape(1, -1) if k == "mask_token" else val
        elif k.startswith("blocks."):
            _, idx, rest = k.split(".", 2)
            base = f"encoder.layer.{idx}."
            if rest.startswith("attn.qkv."):
                kind = rest.rsplit(".", 1)[1]
                for name, part in zip(qkv_names, val.chunk(3, dim=0)):
                    out[f"{base}{name}.{kind}"] = part.contiguous()
            elif rest in ("ls1.gamma", "ls2.gamma"):
                out[f"{base}layer_scale{rest[2]}.lambda1"] = val
            else:
                mod, kind = rest.rsplit(".", 1)
                out[f"{base}{block_map.get(mod, mod)}.{kind}"] = val
        else:
            out[k] = val  # left for the strict check to report
    return out


def load_vit_weights(enc: ViTEncoder, path: str | Path) -> None:
    """Load DINOv2 / DepthAnythingV2 ViT weights from a local file into ``enc`` (strict).

    Accepts ``.safetensors`` or a torch file (read with ``weights_only=True``);
    a DepthAnythingV2 full model is reduced to its ``pretrained.`` backbone.
    Raises CheckpointError naming missing/unexpected/mismatched keys.
    """
    path = Path(path)
    sd = read_state_dict(path)
    if any(k.startswith("pretrained.") for k in sd):  # DepthAnythingV2: keep the ViT only
        sd = {k[len("pretrained."):]: v for k, v in sd.items() if k.startswith("pretrained.")}
    own = enc.vit.state_dict()
    conv = convert_dinov2_state_dict(sd, set(own))
    if "embeddings.mask_token" not in conv and "embeddings.mask_token" in own:
        conv["embeddings.mask_token"] = own["embeddings.mask_token"]  # unused at inference
    check_state_dict(own, conv, str(path))
    enc.vit.load_state_dict(conv, strict=True)
    logger.info("loaded ViT weights from %s", path)
