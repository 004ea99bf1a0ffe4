"""The paper preset (≈133 M parameters): one construction and one small forward pass."""

from __future__ import annotations

import numpy as np
import torch
from safetensors.torch import save_file

from navol.policy.encoder import EncoderConfig, ViTEncoder
from navol.policy.policy import NavPolicy
from navol.policy.presets import policy_config

from .test_navdp_import import _vit


def test_paper_preset_constructs_and_runs():
    torch.manual_seed(0)
    pol = NavPolicy(policy_config("paper")).eval()
    counts = pol.parameter_counts()
    assert 130e6 < counts["total"] < 136e6
    assert counts["rgb_encoder"] == counts["depth_encoder"] == 22_056_576  # ViT-S/14
    assert pol.cfg.num_tokens == 128 and pol.denoiser.num_cond == 132
    rng = np.random.default_rng(0)
    obs = {"rgb": rng.integers(0, 256, (1, 90, 160, 3), dtype=np.uint8),
           "depth": rng.uniform(0, 8, (1, 90, 160)).astype(np.float32), "goal": np.array([[3.0, -1.0]], np.float32),
           "image_goal": rng.integers(0, 256, (1, 90, 160, 3), dtype=np.uint8)}
    res = pol.plan(obs, num_samples=2, sampler="ddim", steps=2, generator=torch.Generator().manual_seed(0))
    assert res.trajectory.shape == (1, 24, 3) and res.values.shape == (1, 2)
    assert torch.isfinite(res.candidates).all()
    feats = pol.goal_features(obs, "image")
    assert feats.shape == (1, 384)
    tok = pol.encode(obs)
    assert tok.shape == (1, 128, 384)
    assert pol.sample(tok, feats, 1, goal_type="image", sampler="ddim", steps=1).shape == (1, 1, 24, 3)


def test_vit_loads_dinov2_and_depthanything_files(tmp_path):
    g = torch.Generator().manual_seed(0)
    orig = _vit("", 64, 1, 3, 17, lambda s: torch.randn(s, generator=g))
    save_file(orig, str(tmp_path / "dinov2.safetensors"))
    save_file({"pretrained." + k: v for k, v in orig.items()} | {"depth_head.x": torch.zeros(2)},
              str(tmp_path / "depth_anything.safetensors"))
    for name in ("dinov2", "depth_anything"):
        cfg = EncoderConfig(kind="dinov2", width=64, patch=14, vit_layers=1, vit_heads=1, vit_pretrain_size=56,
                            weights=str(tmp_path / f"{name}.safetensors"))
        enc = ViTEncoder(3, cfg)
        sd = enc.vit.state_dict()
        assert torch.equal(sd["embeddings.position_embeddings"], orig["pos_embed"])
        assert torch.equal(sd["encoder.layer.0.attention.v_proj.weight"], orig["blocks.0.attn.qkv.weight"][128:])
        assert torch.equal(sd["encoder.layer.0.layer_scale2.lambda1"], orig["blocks.0.ls2.gamma"])
        assert enc(torch.zeros(1, 3, 28, 28)).shape == (1, 4, 64)
