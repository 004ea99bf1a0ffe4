"""How far an imported NavDP checkpoint is from NavDP's own computation (the table in docs/serving.md).

Run:  .venv/bin/python benchmarks/navdp_fidelity.py [--size paper|small] [--seed 0]

Builds a NavDP_Policy-named state dict with random weights of realistic scale
(``paper``: NavDP's full shapes, 1,062 keys; ``small``: the test's), imports it
with ``navol.policy.navdp_import.import_navdp`` and compares, on the same random
inputs, NavOL's forward passes with the reference formulation written from
NavDP's code (``tests/policy/navdp_reference.py``): ViT patch tokens, fused
RGB-D tokens, point and image goal tokens, ε at three diffusion steps and the
critic. ``--before`` also imports the way NavOL did before (transformers'
``size=(16, 16)`` resize of the 37 × 37 table, point third input 0) for contrast.
Max absolute differences; no timing is taken.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import torch
from safetensors.torch import save_file

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from navol.policy import navdp_import  # noqa: E402
from navol.policy.trajectory import target_to_trajectory  # noqa: E402
from tests.policy import navdp_reference as ref  # noqa: E402
from tests.policy.test_navdp_import import navdp_state_dict, realistic_scale  # noqa: E402


def weights(size: str, seed: int):
    g = torch.Generator().manual_seed(seed)
    kw = ({} if size == "paper" else
          dict(width=64, vit_depth=2, d=64, layers=2, memory=2, queries=8, comp_ff=96, pos=1370))
    return realistic_scale(navdp_state_dict(lambda s: torch.randn(s, generator=g), **kw))


def compare(sd, pol, n=1, s=4, seed=1) -> dict[str, float]:
    g = torch.Generator().manual_seed(seed)
    m, size = pol.cfg.memory_size, pol.cfg.preprocess.image_size
    frames = torch.randint(0, 256, (n, m, size, size, 3), generator=g, dtype=torch.uint8)
    depth = torch.rand((n, size, size), generator=g) * 6.0
    goal = torch.tensor([[3.0, -1.5]] * n)
    x = torch.rand((n * s, 24, 3), generator=g) * 2 - 1
    rgb01 = frames.permute(0, 1, 4, 2, 3).float() / 255.0
    width = sd["rgbd_encoder.rgb_model.cls_token"].shape[-1]
    out = {}
    with torch.no_grad():
        cur = (rgb01[:, -1] - ref.MEAN) / ref.STD
        out["ViT patch tokens"] = pol.rgbd_encoder.rgb_model(cur) - ref.vit(sd, "rgbd_encoder.rgb_model.", cur,
                                                                             max(1, width // 64))
        tok = pol.encode_sequence(frames.numpy(), depth.numpy())
        want_tok = ref.rgbd_tokens(sd, rgb01, depth[:, None])
        out["fused RGB-D tokens"] = tok - want_tok
        gt = pol.goal_token(pol.goal_features({"goal": goal}, "point"), n, "point")
        want_gt = ref.point_token(sd, goal)
        out["point goal token"] = gt - want_gt
        img = frames[:, 0].numpy()
        feats = pol.goal_features({"rgb": frames[:, -1].numpy(), "image_goal": img}, "image")
        out["image goal token"] = pol.goal_token(feats, n, "image") - ref.image_token(
            sd, frames[:, 0].permute(0, 3, 1, 2) / 255.0, frames[:, -1].permute(0, 3, 1, 2) / 255.0)
        cache = pol.denoiser.condition(tok, gt)
        eps = []
        for t in (9, 4, 0):
            pol.denoiser.set_time(cache, t)
            eps.append(pol.denoiser.predict_noise(x, cache) - ref.predict_noise(
                sd, x, t, want_gt.repeat_interleave(s, 0), want_tok.repeat_interleave(s, 0)))
        out["eps (t = 9, 4, 0), end to end"] = torch.stack(eps)
        values = pol.critic(tok, target_to_trajectory(x, pol.cfg.target).reshape(n, s, 24, 3))
        out["critic value, end to end"] = values - ref.predict_critic(sd, x, want_tok.repeat_interleave(s, 0)).reshape(n, s)
    return {k: float(v.abs().max()) for k, v in out.items()}


def import_before(path):
    """The import as NavOL did it before: transformers' resize at run time, third input 0."""
    orig_cfg, orig_map = navdp_import.navdp_config, navdp_import.map_navdp_state_dict

    def cfg(sd, base=None, image_size=224, third_input=1.0):
        c = orig_cfg(sd, base, image_size, 0.0)
        vit = dataclasses.replace(c.rgb_encoder, vit_pretrain_size=518)
        return dataclasses.replace(c, rgb_encoder=vit, depth_encoder=vit, goal_encoder=vit)
    navdp_import.navdp_config = cfg
    navdp_import.map_navdp_state_dict = lambda sd, vk=None, src="", pos_grid=None: orig_map(sd, vk, src, None)
    try:
        return navdp_import.import_navdp(path)[0]
    finally:
        navdp_import.navdp_config, navdp_import.map_navdp_state_dict = orig_cfg, orig_map


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=("paper", "small"), default="paper")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--before", action="store_true", help="also measure the import as it was before")
    args = ap.parse_args()
    torch.set_num_threads(1)
    sd = weights(args.size, args.seed)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "navdp.safetensors"
        save_file(sd, str(path))
        rows = {"now": compare(sd, navdp_import.import_navdp(path)[0].eval())}
        if args.before:
            rows["before"] = compare(sd, import_before(path).eval())
    print(f"| quantity ({args.size} shapes, {len(sd)} keys) | " + " | ".join(f"max abs diff, {k}" for k in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for q in rows["now"]:
        print(f"| {q} | " + " | ".join(f"{rows[k][q]:.1e}" for k in rows) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
