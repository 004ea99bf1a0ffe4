"""Held-out diagnostics of policy checkpoints (the ``diag/*`` metrics of training runs).

    python benchmarks/diagnose_policy.py CKPT [CKPT ...] --data HELDOUT_DATASET --out diag.json

For each checkpoint: open-loop error of the executed window (first 1 m) and of the
whole trajectory, first-metre heading error, goal sensitivity and critic Spearman on
the held-out dataset (see ``navol.train.diagnostics``). Two blind references are scored
on the same states (keys ``reference:ahead`` — always drive straight ahead — and
``reference:goal-line`` — the straight line to the goal): a policy that does not beat them
is not using its observations. Writes one JSON object {checkpoint: {metric: value}}.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import torch


class _LineReference(torch.nn.Module):
    """A blind 'policy' for the probe: 24 waypoints 0.25 m apart straight ahead or towards the goal."""

    def __init__(self, towards_goal: bool):
        super().__init__()
        self.towards_goal = towards_goal

    def encode_sequence(self, frames, depth):
        return torch.zeros(frames.shape[0], 1, 1)

    def sample(self, tokens, goal, num_samples, generator=None):
        h = torch.atan2(goal[:, 1], goal[:, 0]) if self.towards_goal else torch.zeros(len(goal))
        s = torch.arange(1, 25) * 0.25
        traj = torch.stack([s[None] * h.cos()[:, None], s[None] * h.sin()[:, None], h[:, None].expand(-1, 24)], -1)
        return traj[:, None].expand(-1, num_samples, -1, -1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="policy checkpoint directories")
    ap.add_argument("--data", required=True, help="held-out dataset written by `navol data collect`")
    ap.add_argument("--num-states", type=int, default=256, help="held-out states used")
    ap.add_argument("--out", required=True, help="JSON file to write")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(1)
    from navol.policy import load_checkpoint
    from navol.train.dataset import ExpertDataset
    from navol.train.diagnostics import DiagnosticsConfig, OpenLoopProbe
    data = ExpertDataset.open(args.data)
    out = {}
    cfg = DiagnosticsConfig(num_states=args.num_states)
    probes: dict[int, OpenLoopProbe] = {}  # one per RGB-memory size: the held-out frames are gathered once

    def probe_for(memory_size: int) -> OpenLoopProbe:
        if memory_size not in probes:
            probes[memory_size] = OpenLoopProbe(data, cfg, memory_size)
        return probes[memory_size]
    ref_probe = probe_for(1)
    for name, towards in (("reference:ahead", False), ("reference:goal-line", True)):
        out[name] = ref_probe.evaluate(_LineReference(towards), critic=False)
    for ck in args.checkpoints:
        policy, _ = load_checkpoint(ck)
        out[ck] = probe_for(policy.cfg.memory_size).evaluate(policy)
        logging.info("%s: %s", ck, out[ck])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
