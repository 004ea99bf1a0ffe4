"""The cost of one offline training step of the cpu-small-v2 recipe, and what a prior of N steps would cost.

Run: ``.venv/bin/python benchmarks/offline_step.py [--data DIR] [--steps 25] [--repeats 2]
[--project recovery-16x] [--critic-every 4]``;
``--profile N`` instead profiles N float32 steps (cProfile) and prints the time of the step's parts.

* step time: ``OfflineTrainer.train_step`` as the recipe's priors run it (``cpu-small`` policy from scratch,
  batch 64, learning rate 5e-4, critic weight 0.002, one torch thread), float32, under
  ``torch.autocast("cpu", dtype=torch.bfloat16)`` (the CPU's bf16 instructions) and float32 with the critic
  trained on every ``--critic-every``-th step only (``navol train offline --critic-every``), ``--repeats``
  fresh trainers each, stepping in turn, the first 5 steps of each dropped (warm-up); the mean and median ms
  per step and each variant's speed ratio to float32 (of means), with the loss of each trainer's last step;
* projection: the training CPU-hours of ``--project``'s prior at the float32 mean (its steps from
  ``navol.experiment.levers``), plus the CPU time its data stage was charged (its ``DONE``), against the
  cpu-small-v2 issue's 6 CPU-core-hours for the whole recipe; and the same projection at the slowest, median
  and fastest rate the committed priors with this step trained at (steps over the training seconds their
  ``DONE`` records; they ran on the machines of several sittings, whose speeds differ).

The dataset must exist (``benchmarks/recipe_cpu_small_v2.py --stage data/recovery-4x`` writes the default).
Timings need a quiet machine: another process on the same core makes every step slower.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

RESULTS = ROOT / "results" / "cpu-small-v2"
COST_BAR_H = 6.0
WARMUP = 5


def _trainer(data, critic_every: int = 1):
    from navol.train.config import offline_preset
    from navol.train.offline import OfflineTrainer
    from navol.train.policy_init import init_policy
    cfg = dataclasses.replace(offline_preset("cpu-small"), data=str(data.path), batch_size=64, lr=5e-4,
                              critic_weight=0.002, critic_every=critic_every)
    policy = init_policy("scratch", cfg.policy_preset, cfg.finetune_encoder, cfg.image_size, 0)
    return OfflineTrainer(cfg, policy, data, None, None, progress=False)


def measure(data_dir: str, steps: int, repeats: int, critic_every: int = 4) -> dict:
    """Seconds per step by variant (float32, bfloat16, float32 with the critic trained on every
    ``critic_every``-th step only), over ``repeats`` fresh trainers each (warm-up dropped). The variants'
    trainers step in turn, one step each, so a change of the machine's load falls on all of them alike.
    The critic variant's steps are not alike (one in ``critic_every`` trains the critic), so the speed
    ratios are of mean step times; medians are given beside them."""
    import torch

    from navol.train.dataset import ExpertDataset
    torch.set_num_threads(1)
    data = ExpertDataset.open(data_dir)  # float32 depth, in memory (the recipe's default)
    sparse = f"critic_every_{critic_every}"
    times: dict[str, list[float]] = {"float32": [], "bfloat16": [], sparse: []}
    losses: dict[str, list[float]] = {m: [] for m in times}
    bf16 = lambda: torch.autocast("cpu", dtype=torch.bfloat16)  # noqa: E731
    for _ in range(repeats):
        trainers = {m: (_trainer(data, critic_every if m == sparse else 1),
                        bf16 if m == "bfloat16" else contextlib.nullcontext) for m in times}
        for i in range(steps):
            for mode, (tr, ctx) in trainers.items():
                t0 = time.perf_counter()
                with ctx():
                    out = tr.train_step()
                if i >= WARMUP:
                    times[mode].append(time.perf_counter() - t0)
                if i == steps - 1:
                    losses[mode].append(round(out["loss"], 4))
    mean = {m: statistics.fmean(t) for m, t in times.items()}
    return {"mean_ms": {m: round(1000 * v, 1) for m, v in mean.items()},
            "median_ms": {m: round(1000 * statistics.median(t), 1) for m, t in times.items()},
            "n": {m: len(t) for m, t in times.items()},
            "bf16_speed_ratio": round(mean["float32"] / mean["bfloat16"], 3),
            f"{sparse}_speed_ratio": round(mean["float32"] / mean[sparse], 3), "last_loss": losses}


#: the parts of a step the profile reports: label -> (file suffix, function name) as cProfile names them
PROFILED = {"forward (PolicyLoss)": ("navol/train/learner.py", "forward"),
            "backward": ("torch/autograd/graph.py", "_engine_run_backward"),
            "encoder (encode_sequence)": ("navol/policy/policy.py", "encode_sequence"),
            "actor (predict_noise)": ("navol/policy/denoiser.py", "predict_noise"),
            "critic (predict_value)": ("navol/policy/denoiser.py", "predict_value")}


def profile(data_dir: str, steps: int) -> dict:
    """ms per step of the parts in PROFILED (cumulative, cProfile) over ``steps`` float32 steps of one trainer
    after its warm-up, and each part's share of the whole step."""
    import cProfile
    import pstats

    import torch

    from navol.train.dataset import ExpertDataset
    torch.set_num_threads(1)
    tr = _trainer(ExpertDataset.open(data_dir))
    for _ in range(WARMUP):
        tr.train_step()
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    for _ in range(steps):
        tr.train_step()
    prof.disable()
    total = (time.perf_counter() - t0) / steps
    stats = pstats.Stats(prof).stats  # (file, line, name) -> (calls, ncalls, tottime, cumtime, callers)
    out = {"step_ms": round(1000 * total, 1)}
    for label, (suffix, name) in PROFILED.items():
        cum = sum(v[3] for (f, _, n), v in stats.items() if f.endswith(suffix) and n == name) / steps
        out[label] = {"ms": round(1000 * cum, 1), "share": round(cum / total, 3)}
    return out


def _done(stage: str) -> dict | None:
    p = RESULTS / stage / "DONE"
    return json.loads(p.read_text()) if p.is_file() else None


def committed_rates() -> dict[str, float]:
    """Steps per training second of the committed priors whose step is this benchmark's (the cpu-small network
    and loss; flags that change only the learning rate), from their DONE (checkpoint, train_seconds)."""
    from navol.experiment.levers import _lever_spec
    out = {}
    for done in sorted((RESULTS / "prior").glob("*/DONE")):
        d, lever = json.loads(done.read_text()), done.parent.name
        try:
            _, flags, _ = _lever_spec(lever)
        except KeyError:  # a stage of a lever no longer defined
            continue
        same = not flags or flags[0] in ("--lr", "--lr-schedule")
        if same and d.get("train_seconds") and str(d.get("checkpoint", "")).startswith("iter-"):
            out[lever] = int(d["checkpoint"][5:]) / float(d["train_seconds"])
    return out


def project(lever: str, step_s: float) -> dict:
    """Training CPU-hours of prior ``lever`` at ``step_s`` per step, plus its data stage's charge."""
    from navol.experiment.levers import ROUND2, LeverStudyConfig
    if lever not in ROUND2:
        raise SystemExit(f"--project {lever!r}: not a round-2 lever ({', '.join(ROUND2)})")
    dataset, scale = ROUND2[lever]
    steps = LeverStudyConfig().prior_steps * scale
    data = _done(f"data/{dataset}")
    data_h = data["core_minutes"] / 60 if data else float("nan")
    train_h = steps * step_s / 3600
    return {"lever": lever, "steps": steps, "train_h": round(train_h, 2), "data_h": round(data_h, 2),
            "total_h": round(train_h + data_h, 2), "bar_h": COST_BAR_H}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default="runs/cpu-small-v2/data/recovery-4x", help="dataset to draw minibatches from")
    p.add_argument("--steps", type=int, default=25, help="steps per trainer (the first 5 are dropped)")
    p.add_argument("--repeats", type=int, default=2, help="fresh trainers per precision")
    p.add_argument("--project", default="recovery-16x", help="the lever whose prior's cost is projected")
    p.add_argument("--profile", type=int, default=0, help="instead: profile this many float32 steps (cProfile) "
                   "and print the time of the step's parts (forward, backward, encoder, actor, critic)")
    p.add_argument("--critic-every", type=int, default=4, help="the third variant trains the critic on every "
                   "k-th step only (navol train offline --critic-every)")
    args = p.parse_args(argv)
    if not (Path(args.data) / "manifest.json").is_file():
        raise SystemExit(f"--data {args.data}: no dataset there (benchmarks/recipe_cpu_small_v2.py "
                         "--stage data/recovery-4x collects it)")
    if args.steps <= WARMUP:
        raise SystemExit(f"--steps must exceed the {WARMUP} warm-up steps")
    if args.profile:
        print(json.dumps({"profile": profile(args.data, args.profile)}, indent=2))
        return 0
    if args.critic_every < 2:
        raise SystemExit(f"--critic-every must be at least 2 (1 is the float32 variant), got {args.critic_every}")
    m = measure(args.data, args.steps, args.repeats, args.critic_every)
    print(json.dumps({"step": m}, indent=2))
    print(json.dumps({"projection_at_this_machine's_rate": project(args.project, m["mean_ms"]["float32"] / 1000)},
                     indent=2))
    rates = committed_rates()
    if rates:
        at = {q: f(rates.values()) for q, f in (("slowest", min), ("median", statistics.median), ("fastest", max))}
        print(json.dumps({"committed_priors_steps_per_s": {k: round(v, 2) for k, v in rates.items()},
                          **{f"projection_at_their_{q}_{v:.2f}_steps_per_s": project(args.project, 1 / v)
                             for q, v in at.items()}}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
