"""Goal encoders: point (NavDP's clip + Linear(3 -> d)), image / pixel (frozen backbone + projection), none."""

import pytest
import torch

from navol.errors import ConfigError
from navol.policy.encoder import EncoderConfig
from navol.policy.goal import ImageGoalEncoder, NoGoalEncoder, PointGoalConfig, PointGoalEncoder


def _identity_point(cfg: PointGoalConfig) -> PointGoalEncoder:
    enc = PointGoalEncoder(3, cfg)
    with torch.no_grad():
        enc.point_encoder.weight.copy_(torch.eye(3))
        enc.point_encoder.bias.zero_()
    return enc


def test_point_goal_is_clipped_and_gets_the_constant_third_input():
    goal = torch.tensor([[12.0, -3.0], [-4.0, -15.0]])
    enc = _identity_point(PointGoalConfig(clip=10.0, third_input=1.0))
    assert torch.equal(enc.features(goal), goal)
    assert enc.embed(enc.features(goal)).tolist() == [[10.0, -3.0, 1.0], [-4.0, -10.0, 1.0]]
    fwd = _identity_point(PointGoalConfig(clip=10.0, forward_only=True))
    assert fwd.embed(goal).tolist() == [[10.0, -3.0, 0.0], [0.0, -10.0, 0.0]]  # x >= 0 as NavDP's agent


def test_point_goal_token_has_the_model_width_and_trains():
    enc = PointGoalEncoder(16, PointGoalConfig())
    out = enc.embed(torch.randn(5, 2))
    out.sum().backward()
    assert out.shape == (5, 16) and enc.point_encoder.weight.grad is not None


def test_image_goal_backbone_is_frozen_and_the_projection_trains():
    enc = ImageGoalEncoder(6, 8, EncoderConfig(kind="conv", width=16, patch=4, hidden=4))
    x = torch.rand(2, 6, 16, 16)
    feats = enc.features(x)
    assert feats.shape == (2, 16) and not feats.requires_grad
    assert not any(p.requires_grad for p in enc.backbone.parameters())
    token = enc.embed(feats)
    token.sum().backward()
    assert token.shape == (2, 8) and enc.project_layer.weight.grad is not None


def test_no_goal_is_a_zero_token():
    enc = NoGoalEncoder(7)
    feats = enc.features(3, torch.device("cpu"))
    assert feats.shape == (3, 0)
    assert torch.equal(enc.embed(feats), torch.zeros(3, 7))


def test_bad_point_goal_clip_names_the_field():
    with pytest.raises(ConfigError, match="PointGoalConfig.clip"):
        PointGoalConfig(clip=0.0)
