"""A small reference formulation of NavDP's computation, written from InternRobotics/NavDP's code.

It works directly on a NavDP-named state dict (no NavOL module is used), so the
importer can be checked against what NavDP computes:

* ``vit``: DINOv2 as DepthAnythingV2's ``dinov2.py`` runs it for NavDP
  (``get_intermediate_layers(x)[0]``: patch embed, class token, the position table
  resized by ``interpolate_pos_encoding`` — bicubic, ``scale_factor=(g + 0.1) / n`` —,
  blocks ``x + ls1·attn(norm1 x)``, ``x + ls2·mlp(norm2 x)``, final norm, class token
  dropped; LayerNorm eps 1e-6, exact GELU).
* ``rgbd_tokens``: ``NavDP_RGBD_Backbone.forward`` (ImageNet-normalised RGB memory,
  depth copied to 3 channels, ``former_pe`` added, ``former_net`` = torch's
  post-norm decoder reading ``former_query``, ``project_layer``).
* ``point_token``: ``point_encoder`` on NavDP's server input ``(x, y, 1)`` after
  ``process_pointgoal`` (clip to ±10, x to [0, 10]).
* ``image_token``: ``NavDP_ImageGoal_Backbone`` (goal and current image /255,
  6 channels, no normalisation, mean over patches, ``project_layer``).
* ``predict_noise`` / ``predict_critic``: ``NavDP_Policy``'s, with
  ``nn.TransformerDecoder`` (pre-norm, GELU, causal mask for ε; goal/time slots
  masked for the critic).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def _sub(sd, prefix):
    return {k[len(prefix):]: v for k, v in sd.items() if k.startswith(prefix)}


def vit(sd, prefix, x, heads):
    """(B, C, S, S) -> (B, P, width) patch tokens, as NavDP's DINOv2."""
    p = _sub(sd, prefix)
    w = p["patch_embed.proj.weight"]
    patch = w.shape[-1]
    tok = F.conv2d(x, w, p["patch_embed.proj.bias"], stride=patch).flatten(2).transpose(1, 2)
    tok = torch.cat([p["cls_token"].expand(x.shape[0], -1, -1), tok], dim=1)
    pos, dim = p["pos_embed"], tok.shape[-1]
    n, g = int(math.sqrt(pos.shape[1] - 1)), x.shape[-1] // patch
    table = pos[:, 1:].reshape(1, n, n, dim).permute(0, 3, 1, 2)
    table = F.interpolate(table, scale_factor=((g + 0.1) / n, (g + 0.1) / n), mode="bicubic", antialias=False)
    tok = tok + torch.cat([pos[:, :1], table.permute(0, 2, 3, 1).reshape(1, g * g, dim)], dim=1)
    depth = 1 + max(int(k.split(".")[1]) for k in p if k.startswith("blocks."))
    for i in range(depth):
        b = _sub(p, f"blocks.{i}.")
        h = F.layer_norm(tok, (dim,), b["norm1.weight"], b["norm1.bias"], 1e-6)
        qkv = F.linear(h, b["attn.qkv.weight"], b["attn.qkv.bias"]).reshape(h.shape[0], h.shape[1], 3, heads, -1)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)
        att = ((q @ k.transpose(-2, -1)) / math.sqrt(q.shape[-1])).softmax(-1) @ v
        att = F.linear(att.transpose(1, 2).reshape(h.shape), b["attn.proj.weight"], b["attn.proj.bias"])
        tok = tok + b["ls1.gamma"] * att
        h = F.layer_norm(tok, (dim,), b["norm2.weight"], b["norm2.bias"], 1e-6)
        h = F.linear(F.gelu(F.linear(h, b["mlp.fc1.weight"], b["mlp.fc1.bias"])), b["mlp.fc2.weight"], b["mlp.fc2.bias"])
        tok = tok + b["ls2.gamma"] * h
    return F.layer_norm(tok, (dim,), p["norm.weight"], p["norm.bias"], 1e-6)[:, 1:]


def _decoder(sd, prefix, d, heads, norm_first, activation):
    layers = 1 + max(int(k[len(prefix):].split(".")[0]) for k in sd if k.startswith(prefix))
    ff = sd[prefix + "0.linear1.weight"].shape[0]
    layer = nn.TransformerDecoderLayer(d, heads, ff, activation=activation, batch_first=True, norm_first=norm_first)
    dec = nn.TransformerDecoder(layer, layers)
    dec.load_state_dict({"layers." + k: v for k, v in _sub(sd, prefix).items()})
    return dec.eval()


def rgbd_tokens(sd, rgb, depth, heads=8):
    """rgb: (N, M, 3, S, S) in [0, 1] oldest first; depth: (N, 1, S, S) [m] -> (N, Q, d)."""
    n, m = rgb.shape[:2]
    width = sd["rgbd_encoder.former_query.position_embedding.weight"].shape[1]
    img = (rgb.reshape(n * m, *rgb.shape[2:]) - MEAN) / STD
    image_token = vit(sd, "rgbd_encoder.rgb_model.", img, width // 64 or 1).reshape(n, -1, width)
    d = torch.where((depth > 5.0) | (depth < 0.1), torch.zeros_like(depth), depth)
    depth_token = vit(sd, "rgbd_encoder.depth_model.", d.expand(-1, 3, -1, -1), width // 64 or 1)
    former = torch.cat([image_token, depth_token], dim=1)
    former = former + sd["rgbd_encoder.former_pe.position_embedding.weight"][: former.shape[1]][None]
    query = sd["rgbd_encoder.former_query.position_embedding.weight"][None].expand(n, -1, -1)
    net = _decoder(sd, "rgbd_encoder.former_net.layers.", width, heads, False, "relu")
    return F.linear(net(query, former), sd["rgbd_encoder.project_layer.weight"], sd["rgbd_encoder.project_layer.bias"])


def point_token(sd, goal):
    """goal (N, 2) [m] -> (N, d): NavDP's server input (x, y, 1), clipped as process_pointgoal."""
    g = torch.cat([goal, torch.ones_like(goal[:, :1])], dim=1).clamp(-10, 10)
    g[:, 0] = g[:, 0].clamp(0, 10)
    return F.linear(g, sd["point_encoder.weight"], sd["point_encoder.bias"])


def image_token(sd, goal_rgb, current_rgb):
    """goal / current images (N, 3, S, S) in [0, 1] -> (N, d)."""
    width = sd["image_encoder.project_layer.weight"].shape[1]
    tok = vit(sd, "image_encoder.imagegoal_encoder.", torch.cat([goal_rgb, current_rgb], 1), width // 64 or 1)
    return F.linear(tok.mean(dim=1), sd["image_encoder.project_layer.weight"], sd["image_encoder.project_layer.bias"])


def _time(t, d):
    half = d // 2
    emb = torch.exp(torch.arange(half) * -(math.log(10000) / (half - 1)))
    emb = t.float()[:, None] * emb[None]
    return torch.cat([emb.sin(), emb.cos()], dim=-1)


def _cond(sd, first, goal, rgbd):
    cond = torch.cat([first, goal, goal, goal, rgbd], dim=1)
    return cond + sd["cond_pos_embed.position_embedding.weight"][: cond.shape[1]][None]


def _actions(sd, x):
    return F.linear(x, sd["input_embed.weight"], sd["input_embed.bias"]) \
        + sd["out_pos_embed.position_embedding.weight"][: x.shape[1]][None]


def predict_noise(sd, x, t, goal_embed, rgbd_embed, heads=8):
    """NavDP_Policy.predict_noise: x (B, K, 3), t int, goal (B, d), rgbd (B, Q, d) -> ε (B, K, 3)."""
    d = rgbd_embed.shape[-1]
    dec = _decoder(sd, "decoder.layers.", d, heads, True, "gelu")
    time = _time(torch.tensor([t]), d)[:, None].expand(x.shape[0], -1, -1)
    cond = _cond(sd, time, goal_embed[:, None], rgbd_embed)
    k = x.shape[1]
    mask = torch.triu(torch.full((k, k), float("-inf")), diagonal=1)
    out = dec(_actions(sd, x), cond, tgt_mask=mask)
    out = F.layer_norm(out, (d,), sd["layernorm.weight"], sd["layernorm.bias"])
    return F.linear(out, sd["action_head.weight"], sd["action_head.bias"])


def predict_critic(sd, x, rgbd_embed, heads=8):
    """NavDP_Policy.predict_critic: x (B, K, 3) network targets, rgbd (B, Q, d) -> (B,)."""
    d = rgbd_embed.shape[-1]
    dec = _decoder(sd, "decoder.layers.", d, heads, True, "gelu")
    zero = torch.zeros_like(rgbd_embed[:, :1])
    cond = _cond(sd, zero, zero, rgbd_embed)
    mask = torch.zeros(x.shape[1], cond.shape[1])
    mask[:, :4] = float("-inf")
    out = dec(_actions(sd, x), cond, memory_mask=mask)
    out = F.layer_norm(out, (d,), sd["layernorm.weight"], sd["layernorm.bias"])
    return F.linear(out.mean(dim=1), sd["critic_head.weight"], sd["critic_head.bias"])[:, 0]
