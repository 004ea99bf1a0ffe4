"""Policy benchmark: parameter counts, per-stage latency, throughput, training speed.

Run:  .venv/bin/python benchmarks/policy.py [--repeats 5] [--paper-batch 8] [--skip-paper]

Prints, per preset: parameter counts per part; latency of one observation
(encode / sample S / rank, separately); rollout (1 sample, no ranking) and
deploy (S samples + critic ranking) latency at batch 64 (``cpu-small``) or
``--paper-batch`` (``paper``); training samples/s on cached tokens. Baselines
are measured in the same process, interleaved with ours:

* ``cpu-small`` vs a plain 4-layer d-128 ``nn.TransformerDecoder`` denoiser
  (memory repeated per sample, K/V recomputed every step), 10 steps × 8
  samples × 64 envs (a straightforward denoiser of that size, as a yardstick).
* ``paper`` vs a NavDP-equivalent network built from the NavDP paper's and
  code's description of it (InternRobotics/NavDP; not NavDP's code): two ViT-S/14 (transformers Dinov2Model) over
  8 memory RGB frames + depth every step, 2-layer compressor with 128 queries,
  16-layer pre-norm ``nn.TransformerDecoder`` with the conditioning repeated per
  sample, diffusers DDPM 10 steps, 16 samples, critic pass.

All figures are medians (the CPU is shared with other jobs, so absolute
numbers are noisy; the ratios compare runs taken in the same process).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
import warnings
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from navol.policy.latency import measure_latency, measure_train_step, median_time, synthetic_obs  # noqa: E402
from navol.policy.policy import NavPolicy  # noqa: E402
from navol.policy.presets import policy_config  # noqa: E402


def sinusoid(t: torch.Tensor, dim: int) -> torch.Tensor:
    half = dim // 2
    f = torch.exp(torch.arange(half) * -(torch.log(torch.tensor(10000.0)) / (half - 1)))
    a = t.float()[:, None] * f[None]
    return torch.cat([a.sin(), a.cos()], -1)


class PlainDenoiser(nn.Module):
    """Reference: torch TransformerDecoder; every sample and step recomputes cross-attention K/V."""

    def __init__(self, d=128, layers=4, heads=4, ff=512, cond=18, horizon=24):
        super().__init__()
        layer = nn.TransformerDecoderLayer(d, heads, ff, 0.0, activation="gelu", batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, layers)
        self.input_embed, self.head = nn.Linear(3, d), nn.Linear(d, 3)
        self.pos = nn.Parameter(torch.zeros(horizon, d))
        self.cond_pos = nn.Parameter(torch.zeros(cond, d))
        self.register_buffer("mask", nn.Transformer.generate_square_subsequent_mask(horizon))
        self.critic_head = nn.Linear(d, 1)
        self.d = d

    @torch.no_grad()
    def run(self, tokens, goal, samples, steps, scheduler):
        n = tokens.shape[0]
        mem = torch.repeat_interleave(torch.cat([goal[:, None], tokens], 1), samples, 0)
        x = torch.randn(n * samples, 24, 3)
        scheduler.set_timesteps(steps)
        for t in scheduler.timesteps:
            tt = sinusoid(t.reshape(1), self.d)[:, None].expand(n * samples, 1, self.d)
            cond = torch.cat([tt, mem], 1) + self.cond_pos[None]
            h = self.decoder(self.input_embed(x) + self.pos, cond, tgt_mask=self.mask)
            x = scheduler.step(self.head(h), t, x).prev_sample
        cond = torch.cat([torch.zeros_like(mem[:, :1]), mem], 1) + self.cond_pos[None]
        h = self.decoder(self.input_embed(x) + self.pos, cond)
        return x, self.critic_head(h.mean(1))


class NavDPReference(nn.Module):
    """NavDP's network as its paper and code describe it, written with torch/transformers modules."""

    def __init__(self, memory=8, d=384, layers=16):
        super().__init__()
        from transformers import Dinov2Config, Dinov2Model

        conf = Dinov2Config(hidden_size=384, num_hidden_layers=12, num_attention_heads=6, intermediate_size=1536,
                            patch_size=14, image_size=518, layerscale_value=1.0)
        self.rgb_model, self.depth_model = Dinov2Model(conf), Dinov2Model(conf)
        self.memory = memory
        self.former_query = nn.Parameter(torch.zeros(memory * 16, 384))
        self.former_pe = nn.Parameter(torch.zeros((memory + 1) * 256, 384))
        self.former_net = nn.TransformerDecoder(nn.TransformerDecoderLayer(384, 8, batch_first=True), 2)
        self.project = nn.Linear(384, d)
        self.point_encoder = nn.Linear(3, d)
        layer = nn.TransformerDecoderLayer(d, 8, 4 * d, activation="gelu", batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, layers)
        self.input_embed, self.action_head, self.critic_head = nn.Linear(3, d), nn.Linear(d, 3), nn.Linear(d, 1)
        self.cond_pos = nn.Parameter(torch.zeros(memory * 16 + 4, d))
        self.out_pos = nn.Parameter(torch.zeros(24, d))
        self.layernorm = nn.LayerNorm(d)
        self.register_buffer("tgt_mask", nn.Transformer.generate_square_subsequent_mask(24))
        critic_mask = torch.zeros(24, memory * 16 + 4)
        critic_mask[:, :4] = float("-inf")
        self.register_buffer("critic_mask", critic_mask)
        from diffusers import DDPMScheduler
        self.scheduler = DDPMScheduler(num_train_timesteps=10, beta_schedule="squaredcos_cap_v2",
                                       clip_sample=True, prediction_type="epsilon")
        self.d = d

    @torch.no_grad()
    def plan(self, images, depth, goal, samples=16):
        """images (B, M, 3, 224, 224) normalised, depth (B, 3, 224, 224) [m], goal (B, 3)."""
        b, m = images.shape[:2]
        img_tok = self.rgb_model(pixel_values=images.reshape(b * m, 3, 224, 224)).last_hidden_state[:, 1:]
        dep_tok = self.depth_model(pixel_values=depth).last_hidden_state[:, 1:]
        tok = torch.cat([img_tok.reshape(b, m * 256, 384), dep_tok], 1) + self.former_pe[None]
        rgbd = self.project(self.former_net(self.former_query[None].expand(b, -1, -1), tok))
        g = self.point_encoder(goal)[:, None]
        rgbd, g = torch.repeat_interleave(rgbd, samples, 0), torch.repeat_interleave(g, samples, 0)
        x = torch.randn(b * samples, 24, 3)
        self.scheduler.set_timesteps(10)
        for t in self.scheduler.timesteps:
            tt = sinusoid(t.reshape(1), self.d)[:, None].expand(b * samples, 1, self.d)
            cond = torch.cat([tt, g, g, g, rgbd], 1) + self.cond_pos[None]
            h = self.decoder(self.input_embed(x) + self.out_pos[None], cond, tgt_mask=self.tgt_mask)
            x = self.scheduler.step(self.action_head(self.layernorm(h)), t, x).prev_sample
        z = torch.zeros_like(g)
        cond = torch.cat([z, z, z, z, rgbd], 1) + self.cond_pos[None]
        h = self.decoder(self.input_embed(x) + self.out_pos[None], cond, memory_mask=self.critic_mask)
        values = self.critic_head(self.layernorm(h).mean(1))[:, 0]
        return torch.cumsum(x / 4, 1).reshape(b, samples, 24, 3), values.reshape(b, samples)


def med(fn, repeats):
    """Median wall time [s] of ``fn()`` over ``repeats`` runs after one warm-up run."""
    return median_time(fn, repeats, warmup=1)


def print_counts(pol):
    counts = pol.parameter_counts()
    print("  parameters: " + ", ".join(f"{k} {v / 1e6:.2f} M" for k, v in counts.items()))


def bench_cpu_small(repeats: int) -> None:
    from diffusers import DDPMScheduler

    print("== cpu-small ==")
    torch.manual_seed(0)
    pol = NavPolicy(policy_config("cpu-small")).eval()
    print_counts(pol)
    one = measure_latency(pol, 1, 8, repeats)
    print("  1 obs, S=8:   " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in one.items()))
    ref = PlainDenoiser().eval()
    sched = DDPMScheduler(num_train_timesteps=10, beta_schedule="squaredcos_cap_v2", clip_sample=True)
    tok, goal = torch.randn(64, 16, 128), torch.randn(64, 128)
    rows = []
    for _ in range(2):  # interleave ours and the reference
        lat = measure_latency(pol, 64, 8, repeats)
        r = med(lambda: ref.run(tok, goal, 8, 10, sched), repeats)
        rows.append((lat, r))
    lat = {k: statistics.median(row[0][k] for row in rows) for k in rows[0][0]}
    r = statistics.median(row[1] for row in rows)
    print("  64 envs, S=8: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in lat.items()))
    print(f"  rollout (1 sample, no rank) 64 envs: {lat['rollout']:.3f} s (goal <= 0.25 s)")
    print(f"  deploy  (8 samples + rank)  64 envs: {lat['deploy']:.3f} s (goal <= 1 s)")
    print(f"  reference plain 4-layer d-128 TransformerDecoder, 10 steps x 8 samples x 64 envs: {r:.3f} s;"
          f" deploy / reference = {lat['deploy'] / r:.2f}")
    print(f"  training: {measure_train_step(pol, 256, repeats):.0f} samples/s on cached tokens (batch 256)")


def bench_paper(repeats: int, batch: int) -> None:
    print("== paper ==")
    torch.manual_seed(0)
    t0 = time.perf_counter()
    pol = NavPolicy(policy_config("paper")).eval()
    print(f"  built in {time.perf_counter() - t0:.1f} s")
    print_counts(pol)
    ref = NavDPReference().eval()
    n_ref = sum(p.numel() for p in ref.parameters())
    print(f"  reference (no image/pixel goal encoders): {n_ref / 1e6:.2f} M parameters")
    obs = synthetic_obs(1, 360, 640)
    imgs, depth, goal = torch.randn(1, 8, 3, 224, 224), torch.rand(1, 3, 224, 224) * 5, torch.randn(1, 3)
    ours, refs, stages = [], [], []
    for _ in range(repeats):  # interleaved
        pol.reset()
        pol.encode(obs)  # memory warm
        t0 = time.perf_counter()
        pol.plan(obs, num_samples=16)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref.plan(imgs, depth, goal, 16)
        refs.append(time.perf_counter() - t0)
    stages = measure_latency(pol, 1, 16, max(1, repeats // 2), height=360, width=640)
    o, r = statistics.median(ours), statistics.median(refs)
    print("  1 obs, S=16 stages: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in stages.items()))
    print(f"  one observation, 16 samples + ranking: ours {o:.2f} s, NavDP-equivalent reference {r:.2f} s, "
          f"ratio {o / r:.2f} (goal <= 0.7)")
    lat = measure_latency(pol, batch, 16, 1, height=360, width=640)
    print(f"  batch {batch}: rollout {lat['rollout']:.2f} s ({batch / lat['rollout']:.1f} obs/s), "
          f"deploy S=16 {lat['deploy']:.2f} s ({batch / lat['deploy']:.1f} obs/s)")
    print(f"  training: {measure_train_step(pol, 16, 2):.1f} samples/s on cached tokens (batch 16)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paper-batch", type=int, default=8)
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--skip-small", action="store_true")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's, 2 here)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore")
    logging.basicConfig(level=logging.WARNING)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; medians; CPU shared with other jobs")
    if not args.skip_small:
        bench_cpu_small(args.repeats)
    if not args.skip_paper:
        bench_paper(args.repeats, args.paper_batch)
    return 0


if __name__ == "__main__":
    sys.exit(main())
