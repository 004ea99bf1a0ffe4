"""The cached-K/V denoiser computes exactly what NavDP's nn.TransformerDecoder formulation computes."""

from __future__ import annotations

import torch
from torch import nn

from navol.policy.attention import sinusoidal_embedding
from navol.policy.denoiser import Denoiser


def _torch_decoder(den: Denoiser, d: int, layers: int) -> nn.TransformerDecoder:
    layer = nn.TransformerDecoderLayer(d, 4, 64, 0.0, activation="gelu", batch_first=True, norm_first=True)
    dec = nn.TransformerDecoder(layer, layers).eval()
    dec.load_state_dict(den.decoder.state_dict())  # same parameter names
    return dec


def test_matches_torch_transformer_decoder_navdp_style():
    torch.manual_seed(0)
    d, layers, n, s, t_tok = 32, 2, 2, 3, 5
    den = Denoiser(d, layers, 4, 64, t_tok, goal_slots=3, horizon=24, waypoints_per_token=1).eval()
    for p in den.parameters():  # non-trivial biases/positions
        nn.init.normal_(p, std=0.2)
    ref = _torch_decoder(den, d, layers)
    tokens, goal = torch.randn(n, t_tok, d), torch.randn(n, d)
    x = torch.randn(n * s, 24, 3)
    t = 7
    with torch.no_grad():
        cache = den.condition(tokens, goal)
        den.set_time(cache, t)
        ours = den.predict_noise(x, cache)
        # NavDP: per-sample repeated conditioning [time, g, g, g, tokens] + positions, causal tgt mask
        rep_tok, rep_goal = tokens.repeat_interleave(s, 0), goal.repeat_interleave(s, 0)[:, None]
        time = sinusoidal_embedding(torch.tensor([t]), d)[:, None].expand(n * s, 1, d)
        cond = torch.cat([time, rep_goal, rep_goal, rep_goal, rep_tok], 1) + den.cond_pos_embed(4 + t_tok)[None]
        tgt = den.input_embed(x) + den.out_pos_embed(24)[None]
        mask = nn.Transformer.generate_square_subsequent_mask(24)
        expected = den.action_head(den.layernorm(ref(tgt, cond, tgt_mask=mask)))
        assert torch.allclose(ours, expected, atol=1e-4)
        # critic: no causal mask, time/goal slots masked (-inf), mean-pool
        value = den.predict_value(x, cache)
        zeros = torch.zeros_like(rep_goal)
        ccond = torch.cat([zeros] * 4 + [rep_tok], 1) + den.cond_pos_embed(4 + t_tok)[None]
        mmask = torch.zeros(24, 4 + t_tok)
        mmask[:, :4] = float("-inf")
        h = den.layernorm(ref(tgt, ccond, memory_mask=mmask))
        assert torch.allclose(value, den.critic_head(h.mean(1))[:, 0], atol=1e-4)


def test_training_condition_matches_inference_cache():
    torch.manual_seed(1)
    den = Denoiser(32, 2, 4, 64, 4, goal_slots=1, horizon=24, waypoints_per_token=2).eval()
    tokens, goal, x = torch.randn(3, 4, 32), torch.randn(3, 32), torch.randn(3, 24, 3)
    with torch.no_grad():
        train = den.predict_noise(x, den.condition(tokens, goal, torch.full((3,), 4)))
        cache = den.condition(tokens, goal)
        den.set_time(cache, 4)
        assert torch.allclose(train, den.predict_noise(x, cache), atol=1e-5)
