"""Imported NavDP weights compute what NavDP computes: tokens, goal tokens, ε and critic within 1e-4.

The reference (tests/policy/navdp_reference.py) is written from NavDP's code and works on the
NavDP-named state dict directly; the policy under test comes out of ``import_navdp``.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import save_file

from navol.policy.navdp_import import import_navdp, navdp_pos_embed
from navol.policy.trajectory import NAVDP_TARGET, target_to_trajectory

from . import navdp_reference as ref
from .test_navdp_import import navdp_state_dict, realistic_scale

TOL = 1e-4
N, M, S, SIZE = 2, 2, 3, 224


def _weights(seed: int = 0):
    """A small NavDP-shaped state dict with weights of realistic scale (norms ~1, a random 37 x 37 table)."""
    g = torch.Generator().manual_seed(seed)

    def make(shape):
        return torch.randn(shape, generator=g)

    sd = navdp_state_dict(make, width=64, vit_depth=2, d=64, layers=2, memory=M, queries=8, comp_ff=96, pos=1370)
    return realistic_scale(sd)


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    sd = _weights()
    path = tmp_path_factory.mktemp("navdp") / "navdp.safetensors"
    save_file(sd, str(path))
    pol, report = import_navdp(path)
    return sd, pol.eval(), report


def _inputs(seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    frames = torch.randint(0, 256, (N, M, SIZE, SIZE, 3), generator=g, dtype=torch.uint8)
    depth = torch.rand((N, SIZE, SIZE), generator=g) * 6.0
    return frames, depth


def test_position_table_is_navdp_interpolation(imported):
    sd, pol, report = imported
    ours = pol.rgbd_encoder.rgb_model.vit.embeddings.position_embeddings
    assert report["pos_grid"] == 16 and ours.shape == (1, 257, 64)
    assert pol.cfg.target == NAVDP_TARGET  # NavDP's trajectory = cumsum(output / 4), yaw included
    table = sd["rgbd_encoder.rgb_model.pos_embed"][:, 1:].reshape(1, 37, 37, 64).permute(0, 3, 1, 2)
    navdp = F.interpolate(table, scale_factor=(16.1 / 37, 16.1 / 37), mode="bicubic", antialias=False)
    assert torch.allclose(ours[0, 1:], navdp.permute(0, 2, 3, 1).reshape(256, 64), atol=1e-6)
    plain = F.interpolate(table, size=(16, 16), mode="bicubic", align_corners=False)
    assert (plain - navdp).abs().max() > 1e-2  # transformers' own resize samples other points
    assert navdp_pos_embed(ours, 16) is ours  # already the target size: unchanged


def test_encoder_tokens_match_navdp(imported):
    sd, pol, _ = imported
    frames, depth = _inputs()
    rgb01 = frames.permute(0, 1, 4, 2, 3).float() / 255.0
    with torch.no_grad():
        patch = pol.rgbd_encoder.rgb_model((rgb01[:, -1] - ref.MEAN) / ref.STD)
        ours = pol.encode_sequence(frames.numpy(), depth.numpy())
        want_patch = ref.vit(sd, "rgbd_encoder.rgb_model.", (rgb01[:, -1] - ref.MEAN) / ref.STD, 1)
        want = ref.rgbd_tokens(sd, rgb01, depth[:, None])
    assert (patch - want_patch).abs().max() < TOL
    assert ours.shape == (N, 8, 64) and (ours - want).abs().max() < TOL


def test_goal_tokens_match_navdp(imported):
    sd, pol, _ = imported
    frames, _ = _inputs()
    goal = torch.tensor([[3.0, -1.5], [-2.0, 12.0]])  # x < 0 and |y| > 10: NavDP's clipping applies
    with torch.no_grad():
        ours = pol.goal_token(pol.goal_features({"goal": goal}, "point"), N, "point")
        assert (ours - ref.point_token(sd, goal)).abs().max() < TOL
        cur, tgt = frames[:, -1], frames[:, 0]
        feats = pol.goal_features({"rgb": cur.numpy(), "image_goal": tgt.numpy()}, "image")
        ours_img = pol.goal_token(feats, N, "image")
        want_img = ref.image_token(sd, tgt.permute(0, 3, 1, 2) / 255.0, cur.permute(0, 3, 1, 2) / 255.0)
    assert (ours_img - want_img).abs().max() < TOL


def test_noise_and_critic_match_navdp(imported):
    sd, pol, _ = imported
    frames, depth = _inputs()
    g = torch.Generator().manual_seed(2)
    x = torch.rand((N * S, 24, 3), generator=g) * 2 - 1
    goal = torch.tensor([[3.0, -1.5], [1.0, 0.5]])
    with torch.no_grad():
        tokens = pol.encode_sequence(frames.numpy(), depth.numpy())
        goal_tok = pol.goal_token(pol.goal_features({"goal": goal}, "point"), N, "point")
        cache = pol.denoiser.condition(tokens, goal_tok)
        rep_tok, rep_goal = tokens.repeat_interleave(S, 0), ref.point_token(sd, goal).repeat_interleave(S, 0)
        for t in (9, 4, 0):
            pol.denoiser.set_time(cache, t)
            eps = pol.denoiser.predict_noise(x, cache)
            want = ref.predict_noise(sd, x, t, rep_goal, rep_tok)
            assert (eps - want).abs().max() < TOL, t
        values = pol.critic(tokens, target_to_trajectory(x, pol.cfg.target).reshape(N, S, 24, 3))
        want_v = ref.predict_critic(sd, x, rep_tok).reshape(N, S)
    assert want_v.abs().max() > 1e-2  # a non-trivial critic
    assert (values - want_v).abs().max() < TOL
