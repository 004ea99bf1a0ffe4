"""Import NavDP / NavOL weights into the ``paper`` preset.

NavDP's released ``navdp-cross-modal.ckpt`` is a torch state dict of
``NavDP_Policy`` (InternRobotics/NavDP, ``baselines/navdp/policy_network.py``);
its ViTs are DepthAnythingV2/DINOv2 ``vits`` backbones in the original DINOv2
naming. The table :data:`NAVDP_KEY_MAP` is the complete mapping, NavDP prefix
-> NavOL prefix (conversion):

================================================  ==================================================  =========
NavDP key prefix                                  NavOL key prefix                                    convert
================================================  ==================================================  =========
rgbd_encoder.rgb_model.                           rgbd_encoder.rgb_model.vit.                         dinov2
rgbd_encoder.depth_model.                         rgbd_encoder.depth_model.vit.                       dinov2
rgbd_encoder.former_query.                        rgbd_encoder.compressor.former_query.               -
rgbd_encoder.former_pe.                           rgbd_encoder.compressor.former_pe.                  -
rgbd_encoder.former_net.                          rgbd_encoder.compressor.former_net.                 -
rgbd_encoder.project_layer.                       rgbd_encoder.compressor.project_layer.              -
point_encoder.                                    goal_encoders.point.point_encoder.                  -
image_encoder.imagegoal_encoder.                  goal_encoders.image.backbone.vit.                   dinov2
image_encoder.project_layer.                      goal_encoders.image.project_layer.                  -
pixel_encoder.pixelgoal_encoder.                  goal_encoders.pixel.backbone.vit.                   dinov2
pixel_encoder.project_layer.                      goal_encoders.pixel.project_layer.                  -
decoder.layers.                                   denoiser.decoder.layers.                            -
input_embed. / cond_pos_embed. / out_pos_embed.   denoiser.<same>                                     -
layernorm. / action_head. / critic_head.          denoiser.<same>                                     -
decoder_layer.                                    (dropped: NavDP's unused template layer)            drop
================================================  ==================================================  =========

``dinov2`` converts ``blocks.i.attn.qkv`` (fused) into transformers' q/k/v
projections, ``ls1/ls2.gamma`` into ``layer_scale{1,2}.lambda1``, ``pos_embed``
/ ``cls_token`` / ``mask_token`` / ``patch_embed.proj`` into ``embeddings.*``
and ``norm`` into ``layernorm`` (see :func:`navol.policy.encoder.convert_dinov2_state_dict`).
NavOL's own buffers (``preprocess.rgb_mean`` / ``rgb_std``) are not in NavDP's
file and are filled with the ImageNet statistics NavDP hard-codes.

The config is inferred from shapes: ViT width/depth (heads = width / 64, as
DINOv2), memory size (``former_pe`` rows / patches per frame − 1), number of
queries, denoiser depth and width, and which goal encoders exist.

NavOL's released policy files (``navol-mpc-iter*.pt``) hold the trained
denoiser/critic. Their exact key names could not be checked here (the file is
not available and the training code lives in NavOL's rsl_rl fork); the
importer accepts NavDP_Policy names (``decoder.layers.*``, ``input_embed``,
``cond_pos_embed``, ``out_pos_embed``, ``layernorm``, ``action_head``,
``critic_head``, optionally ``point_encoder`` and the encoders) under one
optional common prefix (:data:`NAVOL_PREFIXES`), overlays them on the NavDP
weights, and fails with the offending key names otherwise.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from typing import Mapping

import torch

from navol.errors import CheckpointError
from navol.policy.checkpoint import build_for_loading, check_state_dict, read_state_dict
from navol.policy.encoder import convert_dinov2_state_dict
from navol.policy.preprocess import IMAGENET_MEAN, IMAGENET_STD

__all__ = ["NAVDP_KEY_MAP", "NAVOL_PREFIXES", "map_navdp_state_dict", "navdp_config", "import_navdp"]

logger = logging.getLogger(__name__)

#: (NavDP prefix, NavOL prefix or None to drop, conversion) — first match wins.
NAVDP_KEY_MAP: tuple[tuple[str, str | None, str], ...] = (
    ("rgbd_encoder.rgb_model.", "rgbd_encoder.rgb_model.vit.", "dinov2"),
    ("rgbd_encoder.depth_model.", "rgbd_encoder.depth_model.vit.", "dinov2"),
    ("rgbd_encoder.former_query.", "rgbd_encoder.compressor.former_query.", "copy"),
    ("rgbd_encoder.former_pe.", "rgbd_encoder.compressor.former_pe.", "copy"),
    ("rgbd_encoder.former_net.", "rgbd_encoder.compressor.former_net.", "copy"),
    ("rgbd_encoder.project_layer.", "rgbd_encoder.compressor.project_layer.", "copy"),
    ("point_encoder.", "goal_encoders.point.point_encoder.", "copy"),
    ("image_encoder.imagegoal_encoder.", "goal_encoders.image.backbone.vit.", "dinov2"),
    ("image_encoder.project_layer.", "goal_encoders.image.project_layer.", "copy"),
    ("pixel_encoder.pixelgoal_encoder.", "goal_encoders.pixel.backbone.vit.", "dinov2"),
    ("pixel_encoder.project_layer.", "goal_encoders.pixel.project_layer.", "copy"),
    ("decoder.layers.", "denoiser.decoder.layers.", "copy"),
    ("input_embed.", "denoiser.input_embed.", "copy"),
    ("cond_pos_embed.", "denoiser.cond_pos_embed.", "copy"),
    ("out_pos_embed.", "denoiser.out_pos_embed.", "copy"),
    ("layernorm.", "denoiser.layernorm.", "copy"),
    ("action_head.", "denoiser.action_head.", "copy"),
    ("critic_head.", "denoiser.critic_head.", "copy"),
    ("decoder_layer.", None, "drop"),
)

#: Common prefixes stripped from a NavOL policy dict (tried in order).
NAVOL_PREFIXES = ("module.", "model.", "policy.", "actor.", "navi_former.", "navdp.")

#: Buffers NavOL has and NavDP does not; filled from the built model (ImageNet statistics).
FILLED = ("preprocess.rgb_mean", "preprocess.rgb_std")
PREPROCESS_DEFAULTS = {"preprocess.rgb_mean": IMAGENET_MEAN, "preprocess.rgb_std": IMAGENET_STD}


def _vit_target_keys(width: int, depth: int) -> set[str]:
    """transformers' Dinov2Model key names (current attention naming) for width/depth."""
    keys = {"embeddings.cls_token", "embeddings.mask_token", "embeddings.position_embeddings",
            "embeddings.patch_embeddings.projection.weight", "embeddings.patch_embeddings.projection.bias",
            "layernorm.weight", "layernorm.bias"}
    for i in range(depth):
        for m in ("norm1", "norm2", "attention.q_proj", "attention.k_proj", "attention.v_proj",
                  "attention.o_proj", "mlp.fc1", "mlp.fc2"):
            keys |= {f"encoder.layer.{i}.{m}.weight", f"encoder.layer.{i}.{m}.bias"}
        keys |= {f"encoder.layer.{i}.layer_scale1.lambda1", f"encoder.layer.{i}.layer_scale2.lambda1"}
    return keys


def _rule(key: str):
    for src, dst, conv in NAVDP_KEY_MAP:
        if key.startswith(src):
            return src, dst, conv
    return None


def map_navdp_state_dict(sd: Mapping[str, torch.Tensor], vit_keys: Mapping[str, set[str]] | None = None,
                         source: str = "NavDP checkpoint") -> tuple[dict[str, torch.Tensor], list[str]]:
    """Rename a NavDP_Policy state dict to NavOL names -> (mapped, dropped keys).

    Works on meta tensors too (shape-only checks). ``vit_keys`` maps a NavOL ViT
    prefix to its Dinov2Model key names (default: current transformers naming,
    sized from the checkpoint). Raises CheckpointError listing keys no rule covers.
    """
    unknown = sorted(k for k in sd if _rule(k) is None)
    if unknown:
        more = f" ... (+{len(unknown) - 20} more)" if len(unknown) > 20 else ""
        raise CheckpointError(f"{source}: {len(unknown)} keys have no NavDP mapping: "
                              + ", ".join(unknown[:20]) + more)
    out: dict[str, torch.Tensor] = {}
    dropped: list[str] = []
    groups: dict[tuple[str, str], dict[str, torch.Tensor]] = {}
    for key, val in sd.items():
        src, dst, conv = _rule(key)
        if conv == "drop":
            dropped.append(key)
        elif conv == "copy":
            out[dst + key[len(src):]] = val
        else:
            groups.setdefault((src, dst), {})[key[len(src):]] = val
    for (src, dst), sub in groups.items():
        if vit_keys and dst in vit_keys:
            targets = vit_keys[dst]
        else:
            width = sub["cls_token"].shape[-1] if "cls_token" in sub else 384
            depth = 1 + max((int(k.split(".")[1]) for k in sub if k.startswith("blocks.")), default=-1)
            targets = _vit_target_keys(width, depth)
        for k, v in convert_dinov2_state_dict(sub, targets).items():
            out[dst + k] = v
    return out, dropped


def navdp_config(sd: Mapping[str, torch.Tensor], base=None, image_size: int = 224):
    """The NavPolicyConfig matching a NavDP state dict's shapes (``paper`` preset otherwise)."""
    from navol.policy.presets import policy_config

    cfg = base or policy_config("paper")
    try:
        width = sd["rgbd_encoder.rgb_model.cls_token"].shape[-1]
        vit_depth = 1 + max(int(m.group(1)) for k in sd
                            if (m := re.match(r"rgbd_encoder\.rgb_model\.blocks\.(\d+)\.", k)))
        patch = sd["rgbd_encoder.rgb_model.patch_embed.proj.weight"].shape[-1]
        pos = sd["rgbd_encoder.rgb_model.pos_embed"].shape[1] - 1
        queries = sd["rgbd_encoder.former_query.position_embedding.weight"].shape[0]
        pe_rows = sd["rgbd_encoder.former_pe.position_embedding.weight"].shape[0]
        d_model = sd["input_embed.weight"].shape[0]
        layers = 1 + max(int(m.group(1)) for k in sd if (m := re.match(r"decoder\.layers\.(\d+)\.", k)))
        ff = sd["decoder.layers.0.linear1.weight"].shape[0]
        comp_layers = 1 + max(int(m.group(1)) for k in sd
                              if (m := re.match(r"rgbd_encoder\.former_net\.layers\.(\d+)\.", k)))
        comp_ff = sd["rgbd_encoder.former_net.layers.0.linear1.weight"].shape[0]
        cond = sd["cond_pos_embed.position_embedding.weight"].shape[0]
    except (KeyError, ValueError) as e:
        raise CheckpointError(f"NavDP checkpoint: missing or malformed key needed to infer the config: {e}") from None
    patches = (image_size // patch) ** 2
    if pe_rows % patches:
        raise CheckpointError(f"NavDP checkpoint: former_pe has {pe_rows} rows, not a multiple of "
                              f"{patches} patches per {image_size} px frame")
    vit = dataclasses.replace(cfg.rgb_encoder, kind="dinov2", width=width, patch=patch, vit_layers=vit_depth,
                              vit_heads=max(1, width // 64), vit_pretrain_size=int(round(pos ** 0.5)) * patch,
                              weights="")
    goals = tuple(g for g, k in (("point", "point_encoder.weight"),
                                 ("image", "image_encoder.project_layer.weight"),
                                 ("pixel", "pixel_encoder.project_layer.weight")) if k in sd) + ("none",)
    heads = cfg.denoiser.num_heads if d_model % cfg.denoiser.num_heads == 0 else max(1, d_model // 64)
    return dataclasses.replace(
        cfg, d_model=d_model, memory_size=pe_rows // patches - 1, goal_types=goals,
        preprocess=dataclasses.replace(cfg.preprocess, image_size=image_size),
        rgb_encoder=vit, depth_encoder=vit, goal_encoder=vit,
        compressor=dataclasses.replace(cfg.compressor, num_queries=queries, num_layers=comp_layers,
                                       dim_ff=comp_ff, num_heads=8 if width % 8 == 0 else 1),
        denoiser=dataclasses.replace(cfg.denoiser, num_layers=layers, dim_ff=ff, num_heads=heads,
                                     goal_slots=cond - 1 - queries, waypoints_per_token=1),
        name=cfg.name if queries == cfg.compressor.num_queries else f"{cfg.name}-{queries}")


def _strip_prefix(sd: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    if any(_rule(k) for k in sd):
        return dict(sd)
    for p in NAVOL_PREFIXES:
        if all(k.startswith(p) for k in sd):
            return {k[len(p):]: v for k, v in sd.items()}
    return dict(sd)


def import_navdp(navdp_path, navol_path=None, image_size: int = 224):
    """Build a ``paper``-shaped NavPolicy from NavDP's checkpoint (+ optional NavOL policy dict).

    Strict: unmapped keys, missing keys and shape mismatches raise CheckpointError.
    Returns (policy, report) where report lists dropped / filled / overlaid keys.
    """
    from navol.policy.policy import NavPolicy

    navdp = read_state_dict(navdp_path)
    cfg = navdp_config(navdp, image_size=image_size)
    policy = build_for_loading(NavPolicy, cfg)
    own = policy.state_dict()
    vit_keys = {p: {k[len(p):] for k in own if k.startswith(p)}
                for p in ("rgbd_encoder.rgb_model.vit.", "rgbd_encoder.depth_model.vit.",
                          "goal_encoders.image.backbone.vit.", "goal_encoders.pixel.backbone.vit.")}
    mapped, dropped = map_navdp_state_dict(navdp, vit_keys, str(navdp_path))
    overlaid: list[str] = []
    if navol_path is not None:
        navol = _strip_prefix(read_state_dict(navol_path))
        extra, _ = map_navdp_state_dict(navol, vit_keys, str(navol_path))
        missing_den = sorted(k for k in own if k.startswith("denoiser.") and k not in extra)
        if missing_den:
            raise CheckpointError(f"{navol_path}: NavOL policy dict lacks denoiser/critic keys: "
                                  + ", ".join(missing_den[:20]))
        bad = sorted(k for k in extra if k not in mapped)
        if bad:
            raise CheckpointError(f"{navol_path}: keys not in the NavDP network: " + ", ".join(bad[:20]))
        check_state_dict({k: mapped[k] for k in extra}, extra, str(navol_path))
        mapped.update(extra)
        overlaid = sorted(extra)
    for k in FILLED:
        mapped.setdefault(k, torch.tensor(PREPROCESS_DEFAULTS[k]).view(1, 3, 1, 1))
    check_state_dict(own, mapped, str(navdp_path))
    policy.load_state_dict(mapped, strict=True)
    report = {"dropped": dropped, "filled": list(FILLED), "overlaid": overlaid, "preset": cfg.name,
              "num_navdp_keys": len(navdp)}
    logger.info("imported %d NavDP keys (%d dropped)%s", len(navdp), len(dropped),
                f", {len(overlaid)} NavOL keys overlaid" if overlaid else "")
    return policy, report
