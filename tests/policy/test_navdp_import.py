"""NavDP key mapping: a state dict with NavDP's names and shapes (from its public code) maps completely."""

from __future__ import annotations


import pytest
import torch
from safetensors.torch import save_file

from navol.errors import CheckpointError
from navol.policy.checkpoint import load_checkpoint, save_checkpoint
from navol.policy.weights import check_state_dict
from navol.policy.navdp_import import IGNORE_REASONS, import_navdp, map_navdp_state_dict
from navol.policy.policy import NavPolicy
from navol.policy.presets import policy_config


def _vit(prefix, width, depth, in_ch, pos, make, patch=14):
    sd = {f"{prefix}cls_token": (1, 1, width), f"{prefix}pos_embed": (1, pos, width),
          f"{prefix}mask_token": (1, width), f"{prefix}patch_embed.proj.weight": (width, in_ch, patch, patch),
          f"{prefix}patch_embed.proj.bias": (width,), f"{prefix}norm.weight": (width,), f"{prefix}norm.bias": (width,)}
    for i in range(depth):
        b = f"{prefix}blocks.{i}."
        sd.update({b + "norm1.weight": (width,), b + "norm1.bias": (width,),
                   b + "attn.qkv.weight": (3 * width, width), b + "attn.qkv.bias": (3 * width,),
                   b + "attn.proj.weight": (width, width), b + "attn.proj.bias": (width,),
                   b + "ls1.gamma": (width,), b + "norm2.weight": (width,), b + "norm2.bias": (width,),
                   b + "mlp.fc1.weight": (4 * width, width), b + "mlp.fc1.bias": (4 * width,),
                   b + "mlp.fc2.weight": (width, 4 * width), b + "mlp.fc2.bias": (width,), b + "ls2.gamma": (width,)})
    return {k: make(s) for k, s in sd.items()}


def _decoder_layer(prefix, d, ff, make):
    shapes = {"self_attn.in_proj_weight": (3 * d, d), "self_attn.in_proj_bias": (3 * d,),
              "self_attn.out_proj.weight": (d, d), "self_attn.out_proj.bias": (d,),
              "multihead_attn.in_proj_weight": (3 * d, d), "multihead_attn.in_proj_bias": (3 * d,),
              "multihead_attn.out_proj.weight": (d, d), "multihead_attn.out_proj.bias": (d,),
              "linear1.weight": (ff, d), "linear1.bias": (ff,), "linear2.weight": (d, ff), "linear2.bias": (d,),
              "norm1.weight": (d,), "norm1.bias": (d,), "norm2.weight": (d,), "norm2.bias": (d,),
              "norm3.weight": (d,), "norm3.bias": (d,)}
    return {prefix + k: make(s) for k, s in shapes.items()}


def realistic_scale(sd: dict) -> dict:
    """Rescale N(0, 1) draws in place to a trained model's scale: norms ~1, layer scales ~0.5,
    fan-in-scaled matrices, N(0, 1) position / class tables. Returns ``sd``."""
    for k, v in sd.items():
        if k.endswith("norm.weight") or ".norm" in k and k.endswith("weight") or k.startswith("layernorm.w"):
            sd[k] = 1.0 + 0.1 * v
        elif k.endswith("gamma"):
            sd[k] = 0.5 + 0.1 * v
        elif not (k.endswith("pos_embed") or "position_embedding" in k or k.endswith("cls_token")):
            sd[k] = v * (0.5 / v.shape[-1] ** 0.5 if v.ndim > 1 else 0.05)
    return sd


def navdp_state_dict(make, width=384, vit_depth=12, d=384, layers=16, memory=8, queries=128,
                     patches=256, comp_ff=2048, pos=1370):
    """NavDP_Policy's state dict layout (names/shapes learned from InternRobotics/NavDP)."""
    sd = {}
    sd.update(_vit("rgbd_encoder.rgb_model.", width, vit_depth, 3, pos, make))
    sd.update(_vit("rgbd_encoder.depth_model.", width, vit_depth, 3, pos, make))
    sd["rgbd_encoder.former_query.position_embedding.weight"] = make((queries, width))
    sd["rgbd_encoder.former_pe.position_embedding.weight"] = make(((memory + 1) * patches, width))
    for i in range(2):
        sd.update(_decoder_layer(f"rgbd_encoder.former_net.layers.{i}.", width, comp_ff, make))
    sd["rgbd_encoder.project_layer.weight"], sd["rgbd_encoder.project_layer.bias"] = make((d, width)), make((d,))
    sd["point_encoder.weight"], sd["point_encoder.bias"] = make((d, 3)), make((d,))
    sd.update(_vit("pixel_encoder.pixelgoal_encoder.", width, vit_depth, 4, pos, make))
    sd["pixel_encoder.project_layer.weight"], sd["pixel_encoder.project_layer.bias"] = make((d, width)), make((d,))
    sd.update(_vit("image_encoder.imagegoal_encoder.", width, vit_depth, 6, pos, make))
    sd["image_encoder.project_layer.weight"], sd["image_encoder.project_layer.bias"] = make((d, width)), make((d,))
    sd.update(_decoder_layer("decoder_layer.", d, 4 * d, make))
    for i in range(layers):
        sd.update(_decoder_layer(f"decoder.layers.{i}.", d, 4 * d, make))
    sd["input_embed.weight"], sd["input_embed.bias"] = make((d, 3)), make((d,))
    sd["cond_pos_embed.position_embedding.weight"] = make((queries + 4, d))
    sd["out_pos_embed.position_embedding.weight"] = make((24, d))
    sd["layernorm.weight"], sd["layernorm.bias"] = make((d,)), make((d,))
    sd["action_head.weight"], sd["action_head.bias"] = make((3, d)), make((3,))
    sd["critic_head.weight"], sd["critic_head.bias"] = make((1, d)), make((1,))
    return sd


def test_full_navdp_mapping_is_complete_and_strict():
    meta = navdp_state_dict(lambda s: torch.empty(s, device="meta"))
    with torch.device("meta"):
        model = NavPolicy(policy_config("paper"))
    own = model.state_dict()
    mapped, dropped = map_navdp_state_dict(meta)
    assert all(k.startswith("decoder_layer.") for k in dropped) and len(dropped) == 18
    mapped.update({k: own[k] for k in ("preprocess.rgb_mean", "preprocess.rgb_std")})
    check_state_dict(own, mapped, "synthetic NavDP")  # raises on any gap
    n_navdp = sum(v.numel() for k, v in meta.items() if not k.startswith("decoder_layer."))
    assert n_navdp == sum(p.numel() for p in model.parameters())
    assert 130e6 < n_navdp < 136e6  # NavDP ≈ 133 M with all goal encoders
    bad = dict(meta)
    bad["rgbd_encoder.surprise.weight"] = torch.empty(1, device="meta")
    with pytest.raises(CheckpointError, match="rgbd_encoder.surprise.weight"):
        map_navdp_state_dict(bad)
    short = dict(meta)
    short.pop("critic_head.bias")
    mapped, _ = map_navdp_state_dict(short)
    with pytest.raises(CheckpointError, match="missing .*denoiser.critic_head.bias"):
        check_state_dict(own, mapped, "synthetic NavDP")


def test_import_small_navdp_checkpoint_end_to_end(tmp_path):
    g = torch.Generator().manual_seed(0)
    sd = navdp_state_dict(lambda s: torch.randn(s, generator=g) * 0.02, width=64, vit_depth=1, d=64,
                          layers=2, memory=2, queries=8, comp_ff=64, pos=17)
    save_file(sd, str(tmp_path / "navdp.safetensors"))
    navol = {"actor." + k: v * 2 for k, v in sd.items() if k.split(".")[0] in
             ("decoder", "input_embed", "cond_pos_embed", "out_pos_embed", "layernorm", "action_head", "critic_head")}
    save_file(navol, str(tmp_path / "navol.safetensors"))
    pol, report = import_navdp(tmp_path / "navdp.safetensors", tmp_path / "navol.safetensors")
    assert pol.cfg.memory_size == 2 and pol.cfg.num_tokens == 8 and pol.cfg.denoiser.num_layers == 2
    own = pol.state_dict()
    qkv = sd["rgbd_encoder.rgb_model.blocks.0.attn.qkv.weight"]
    assert torch.equal(own["rgbd_encoder.rgb_model.vit.encoder.layer.0.attention.k_proj.weight"], qkv[64:128])
    assert torch.equal(own["denoiser.decoder.layers.1.linear1.weight"], 2 * sd["decoder.layers.1.linear1.weight"])
    assert torch.equal(own["goal_encoders.point.point_encoder.weight"], sd["point_encoder.weight"])
    assert report["overlaid"] and len(report["dropped"]) == 18
    save_checkpoint(tmp_path / "out", pol)
    again, _ = load_checkpoint(tmp_path / "out")
    obs_tok = torch.randn(1, 8, 64)
    a = pol.eval().critic(obs_tok, torch.zeros(1, 2, 24, 3))
    assert torch.equal(a, again.eval().critic(obs_tok, torch.zeros(1, 2, 24, 3)))
    extra = dict(navol)
    extra["actor.bogus.weight"] = torch.zeros(1)
    save_file(extra, str(tmp_path / "extra.safetensors"))
    _, report = import_navdp(tmp_path / "navdp.safetensors", tmp_path / "extra.safetensors")
    assert report["navol_ignored"] == {"actor.bogus.weight": IGNORE_REASONS["unknown"]}
    short = {k: v for k, v in navol.items() if k != "actor.critic_head.bias"}
    save_file(short, str(tmp_path / "short.safetensors"))
    with pytest.raises(CheckpointError, match="denoiser.critic_head.bias"):
        import_navdp(tmp_path / "navdp.safetensors", tmp_path / "short.safetensors")


def _small(seed=0):
    g = torch.Generator().manual_seed(seed)
    return navdp_state_dict(lambda s: torch.randn(s, generator=g) * 0.02, width=64, vit_depth=1, d=64,
                            layers=1, memory=1, queries=4, comp_ff=32, pos=17)


def test_real_world_checkpoint_variants_load_and_report_ignored_keys(tmp_path):
    """A DDP/Lightning-style file: nested state dict, module. prefixes, EMA copies, optimizer, epoch."""
    sd = _small()
    wrapped = {"module." + k: v for k, v in sd.items()}
    wrapped["module.noise_scheduler_betas"] = torch.zeros(10)
    wrapped["module.version"] = 3
    wrapped["ema.point_encoder.weight"] = torch.zeros(64, 3)
    wrapped["module.point_encoder.weight_unused_copy"] = torch.zeros(1)
    wrapped["point_encoder.bias"] = torch.ones(64)  # also present under module.: the first one wins
    torch.save({"epoch": 7, "optimizer": {"state": {}, "param_groups": [{"lr": 1e-4}]}, "state_dict": wrapped},
               tmp_path / "navdp.ckpt")
    pol, report = import_navdp(tmp_path / "navdp.ckpt")
    own = pol.state_dict()
    assert torch.equal(own["goal_encoders.point.point_encoder.weight"], sd["point_encoder.weight"])
    ign = report["ignored"]
    assert ign["epoch"] == ign["optimizer"] == IGNORE_REASONS["entry"]
    assert ign["module.version"] == IGNORE_REASONS["tensor"]
    assert ign["ema.point_encoder.weight"] == IGNORE_REASONS["unknown"]
    assert ign["module.noise_scheduler_betas"] == IGNORE_REASONS["unknown"]
    assert ign["module.point_encoder.bias"] == IGNORE_REASONS["duplicate"]
    assert ign["module.decoder_layer.norm1.weight"] == IGNORE_REASONS["template"]
    assert torch.equal(own["goal_encoders.point.point_encoder.bias"], torch.ones(64))
    unused = [k for k, r in ign.items() if r == IGNORE_REASONS["unused"]]
    assert unused == ["goal_encoders.point.point_encoder.weight_unused_copy"]
    assert pol.cfg.point_goal.third_input == 1.0 and pol.cfg.point_goal.forward_only


def test_missing_model_keys_still_fail_by_name(tmp_path):
    sd = _small()
    for k in ("critic_head.bias", "rgbd_encoder.rgb_model.blocks.0.ls1.gamma"):
        sd.pop(k)
    torch.save({"model": sd, "step": 1}, tmp_path / "navdp.pt")
    with pytest.raises(CheckpointError, match="denoiser.critic_head.bias.*|.*layer_scale1") as e:
        import_navdp(tmp_path / "navdp.pt")
    assert "critic_head.bias" in str(e.value) and "layer_scale1.lambda1" in str(e.value)
    torch.save({"epoch": 1, "weights": [1, 2]}, tmp_path / "empty.pt")
    with pytest.raises(CheckpointError, match="no state dict of tensors"):
        import_navdp(tmp_path / "empty.pt")
