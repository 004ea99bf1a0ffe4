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

What NavDP computes, reproduced at import:

* **Position table**: NavDP's DINOv2 (DepthAnythingV2's ``dinov2.py``,
  ``interpolate_pos_encoding``) resizes the 37 × 37 table at every forward with
  ``F.interpolate(scale_factor=(16 + 0.1) / 37, mode="bicubic")``; transformers'
  Dinov2 uses ``size=(16, 16)``, which samples other points (tables differ by up to
  0.12). The importer pre-interpolates the table NavDP's way
  (:func:`navdp_pos_embed`) and builds the ViTs for the input size, so no
  interpolation runs at inference.
* **Point goal**: NavDP's server (``navdp_server.py``) feeds ``(x, y, 1)`` to
  ``point_encoder``; the imported config sets ``point_goal.third_input = 1`` (and
  ``forward_only``, NavDP's ``process_pointgoal`` clip of x to [0, 10]).

Real-world files: NavDP loads with ``strict=False``. The importer accepts a state
dict nested in a dict (``state_dict``, ``model``, ...), ``module.`` (and similar)
prefixes, and extra entries that are not model weights; every key it does not use
is reported with the reason (:data:`IGNORE_REASONS`). Missing model keys and shape
mismatches still fail, naming the keys.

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
from typing import Any, Mapping

import torch
import torch.nn.functional as F

from navol.errors import CheckpointError
from navol.policy.weights import build_for_loading, check_state_dict, read_weights_file
from navol.policy.encoder import convert_dinov2_state_dict
from navol.policy.preprocess import IMAGENET_MEAN, IMAGENET_STD
from navol.policy.trajectory import NAVDP_TARGET

__all__ = ["NAVDP_KEY_MAP", "NAVOL_PREFIXES", "IGNORE_REASONS", "map_navdp_state_dict", "navdp_config",
           "navdp_pos_embed", "unwrap_checkpoint", "import_navdp"]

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

#: Common prefixes stripped from a key that has no mapping (DataParallel/DDP ``module.``,
#: ``torch.compile``'s ``_orig_mod.``, wrappers), repeatedly, while the rest has one.
NAVOL_PREFIXES = ("module.", "_orig_mod.", "model.", "policy.", "actor.", "navi_former.", "navdp.")

#: Entries of a checkpoint file that may hold the state dict (tried in order, nested at most 3 deep).
STATE_DICT_ENTRIES = ("state_dict", "model_state_dict", "model", "module", "net", "navi_former", "policy")

#: Why a key of the file is not loaded (the report lists every ignored key with one of these).
IGNORE_REASONS = {
    "entry": "top-level entry of the file beside the state dict (not model weights)",
    "tensor": "not a tensor",
    "template": "NavDP's unused template layer (decoder_layer.*; NavDP_Policy never calls it)",
    "unknown": "no NavDP_Policy parameter has this name",
    "unused": "maps to a name the NavOL model does not have",
    "duplicate": "same name as another key once its prefix is stripped (unprefixed keys win, then file order)",
}

#: NavDP's ``interpolate_offset`` (DINOv2 without registers: 0.1).
NAVDP_INTERPOLATE_OFFSET = 0.1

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


def navdp_pos_embed(pos_embed: torch.Tensor, grid: int, offset: float = NAVDP_INTERPOLATE_OFFSET) -> torch.Tensor:
    """A DINOv2 position table (1, 1 + n², C) resized NavDP's way -> (1, 1 + grid², C).

    As DINOv2's ``interpolate_pos_encoding`` in NavDP's ``depth_anything_v2/dinov2.py``:
    bicubic, ``scale_factor = (grid + offset) / n``, no antialiasing, computed in
    float32; the class-token row is kept. A table already of the target size is
    returned unchanged.
    """
    rows = pos_embed.shape[1] - 1
    n = int(round(rows ** 0.5))
    if n * n != rows:
        raise CheckpointError(f"pos_embed: {rows} patch rows are not a square grid")
    if n == grid:
        return pos_embed
    dim = pos_embed.shape[-1]
    table = pos_embed.float()
    patch = table[:, 1:].reshape(1, n, n, dim).permute(0, 3, 1, 2)
    scale = (grid + offset) / n
    patch = F.interpolate(patch, scale_factor=(scale, scale), mode="bicubic", antialias=False)
    if patch.shape[-2:] != (grid, grid):
        raise CheckpointError(f"pos_embed: NavDP's interpolation of {n}x{n} gave {tuple(patch.shape[-2:])}, "
                              f"not {grid}x{grid}")
    patch = patch.permute(0, 2, 3, 1).reshape(1, grid * grid, dim)
    return torch.cat([table[:, :1], patch], dim=1).to(pos_embed.dtype)


def map_navdp_state_dict(sd: Mapping[str, torch.Tensor], vit_keys: Mapping[str, set[str]] | None = None,
                         source: str = "NavDP checkpoint",
                         pos_grid: int | None = None) -> tuple[dict[str, torch.Tensor], list[str]]:
    """Rename a NavDP_Policy state dict to NavOL names -> (mapped, dropped keys).

    Works on meta tensors too (shape-only checks). ``vit_keys`` maps a NavOL ViT
    prefix to its Dinov2Model key names (default: current transformers naming,
    sized from the checkpoint). ``pos_grid``: resize every ViT position table to
    this many patches per side with NavDP's interpolation (None: keep the tables).
    Raises CheckpointError listing keys no rule covers.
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
        if pos_grid is not None and "pos_embed" in sub:
            sub = {**sub, "pos_embed": navdp_pos_embed(sub["pos_embed"], pos_grid)}
        for k, v in convert_dinov2_state_dict(sub, targets).items():
            out[dst + k] = v
    return out, dropped


def _normalise_key(key: str) -> str | None:
    """``key`` with wrapper prefixes stripped until a NavDP rule covers it (None: none does)."""
    k = key
    while _rule(k) is None:
        p = next((p for p in NAVOL_PREFIXES if k.startswith(p)), None)
        if p is None:
            return None
        k = k[len(p):]
    return k


def unwrap_checkpoint(obj: Any, source: str) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """A loaded checkpoint file -> (NavDP-named tensors, {ignored key: reason}).

    Finds the state dict (the file itself, or nested under one of
    :data:`STATE_DICT_ENTRIES`), strips wrapper prefixes (:data:`NAVOL_PREFIXES`)
    and sets aside what is not a NavDP_Policy parameter, each with a reason of
    :data:`IGNORE_REASONS`. Raises CheckpointError when no state dict is found.
    """
    ignored: dict[str, str] = {}
    for _ in range(3):
        if not isinstance(obj, Mapping) or any(isinstance(v, torch.Tensor) for v in obj.values()):
            break
        entry = next((e for e in STATE_DICT_ENTRIES if isinstance(obj.get(e), Mapping)), None)
        if entry is None:
            break
        ignored.update({str(k): IGNORE_REASONS["entry"] for k in obj if k != entry})
        obj = obj[entry]
    if not isinstance(obj, Mapping) or not any(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{source}: no state dict of tensors found (looked at the file and its entries "
                              f"{', '.join(STATE_DICT_ENTRIES)})")
    sd: dict[str, torch.Tensor] = {}
    direct_first = sorted(obj.items(), key=lambda kv: _rule(str(kv[0])) is None)  # stable: file order otherwise
    for key, val in direct_first:
        name = _normalise_key(str(key)) if isinstance(val, torch.Tensor) else None
        if not isinstance(val, torch.Tensor):
            ignored[str(key)] = IGNORE_REASONS["tensor"]
        elif name is None:
            ignored[str(key)] = IGNORE_REASONS["unknown"]
        elif name in sd:
            ignored[str(key)] = IGNORE_REASONS["duplicate"]
        elif _rule(name)[2] == "drop":
            ignored[str(key)] = IGNORE_REASONS["template"]
        else:
            sd[name] = val
    return sd, ignored


def navdp_config(sd: Mapping[str, torch.Tensor], base=None, image_size: int = 224, third_input: float = 1.0):
    """The NavPolicyConfig matching a NavDP state dict's shapes (``paper`` preset otherwise).

    The ViTs are built for ``image_size`` (their position table has
    (image_size / patch)² + 1 rows: the importer pre-interpolates NavDP's table);
    ``third_input`` is the point encoder's constant input (NavDP's server: 1).
    """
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
                              vit_heads=max(1, width // 64), vit_pretrain_size=image_size, weights="")
    if int(round(pos ** 0.5)) ** 2 != pos:
        raise CheckpointError(f"NavDP checkpoint: pos_embed has {pos} patch rows, not a square grid")
    goals = tuple(g for g, k in (("point", "point_encoder.weight"),
                                 ("image", "image_encoder.project_layer.weight"),
                                 ("pixel", "pixel_encoder.project_layer.weight")) if k in sd) + ("none",)
    heads = cfg.denoiser.num_heads if d_model % cfg.denoiser.num_heads == 0 else max(1, d_model // 64)
    return dataclasses.replace(
        cfg, d_model=d_model, memory_size=pe_rows // patches - 1, goal_types=goals,
        preprocess=dataclasses.replace(cfg.preprocess, image_size=image_size),
        rgb_encoder=vit, depth_encoder=vit, goal_encoder=vit,
        point_goal=dataclasses.replace(cfg.point_goal, forward_only=True, third_input=float(third_input)),
        target=NAVDP_TARGET,  # NavDP: trajectory = cumsum(output / 4), yaw included
        compressor=dataclasses.replace(cfg.compressor, num_queries=queries, num_layers=comp_layers,
                                       dim_ff=comp_ff, num_heads=8 if width % 8 == 0 else 1),
        denoiser=dataclasses.replace(cfg.denoiser, num_layers=layers, dim_ff=ff, num_heads=heads,
                                     goal_slots=cond - 1 - queries, waypoints_per_token=1),
        name=cfg.name if queries == cfg.compressor.num_queries else f"{cfg.name}-{queries}")


def _load_navol_overlay(navol_path, vit_keys, own, mapped, pos_grid: int) -> tuple[dict, dict[str, str]]:
    """The denoiser/critic (+ optional encoders) of a NavOL policy file, checked against NavDP's."""
    navol, ignored = unwrap_checkpoint(read_weights_file(navol_path), str(navol_path))
    extra, _ = map_navdp_state_dict(navol, vit_keys, str(navol_path), pos_grid)
    missing_den = sorted(k for k in own if k.startswith("denoiser.") and k not in extra)
    if missing_den:
        raise CheckpointError(f"{navol_path}: NavOL policy dict lacks denoiser/critic keys: "
                              + ", ".join(missing_den[:20]))
    for k in sorted(k for k in extra if k not in mapped):
        ignored[k] = IGNORE_REASONS["unused"]
        del extra[k]
    check_state_dict({k: mapped[k] for k in extra}, extra, str(navol_path))
    return extra, ignored


def import_navdp(navdp_path, navol_path=None, image_size: int = 224, third_input: float = 1.0):
    """Build a ``paper``-shaped NavPolicy from NavDP's checkpoint (+ optional NavOL policy dict).

    Accepts what NavDP's ``strict=False`` load accepts (nested state dicts,
    wrapper prefixes, extra entries) and reports every key it does not use;
    missing model keys and shape mismatches raise CheckpointError naming them.
    Returns (policy, report): report["ignored"] / ["navol_ignored"] map each unused
    key to its reason; also dropped / filled / overlaid keys, the preset name.
    """
    from navol.policy.policy import NavPolicy

    navdp, ignored = unwrap_checkpoint(read_weights_file(navdp_path), str(navdp_path))
    cfg = navdp_config(navdp, image_size=image_size, third_input=third_input)
    policy = build_for_loading(NavPolicy, cfg)
    own = policy.state_dict()
    vit_keys = {p: {k[len(p):] for k in own if k.startswith(p)}
                for p in ("rgbd_encoder.rgb_model.vit.", "rgbd_encoder.depth_model.vit.",
                          "goal_encoders.image.backbone.vit.", "goal_encoders.pixel.backbone.vit.")}
    grid = image_size // cfg.rgb_encoder.patch
    mapped, _ = map_navdp_state_dict(navdp, vit_keys, str(navdp_path), pos_grid=grid)
    for k in sorted(k for k in mapped if k not in own):
        ignored[k] = IGNORE_REASONS["unused"]
        del mapped[k]
    overlaid: list[str] = []
    navol_ignored: dict[str, str] = {}
    if navol_path is not None:
        extra, navol_ignored = _load_navol_overlay(navol_path, vit_keys, own, mapped, grid)
        mapped.update(extra)
        overlaid = sorted(extra)
    for k in FILLED:
        mapped.setdefault(k, torch.tensor(PREPROCESS_DEFAULTS[k]).view(1, 3, 1, 1))
    check_state_dict(own, mapped, str(navdp_path))
    policy.load_state_dict(mapped, strict=True)
    dropped = sorted(k for k, r in ignored.items() if r == IGNORE_REASONS["template"])
    report = {"ignored": ignored, "navol_ignored": navol_ignored, "dropped": dropped, "filled": list(FILLED),
              "overlaid": overlaid, "preset": cfg.name, "num_navdp_keys": len(navdp) + len(dropped),
              "third_input": float(third_input), "pos_grid": grid}
    for k, r in {**ignored, **navol_ignored}.items():
        logger.info("ignored %s: %s", k, r)
    logger.info("imported %d NavDP keys (%d ignored)%s", len(navdp), len(ignored),
                f", {len(overlaid)} NavOL keys overlaid" if overlaid else "")
    return policy, report
