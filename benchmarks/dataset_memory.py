"""What holding a dataset's depth images in half precision saves and what it changes.

Run: ``.venv/bin/python benchmarks/dataset_memory.py [--data DIR] [--checkpoint DIR] [--samples 512]``.

* memory: the dataset opened three ways in a fresh process each: loaded with float32 depth (as collected),
  loaded with float16 depth (``navol train offline --data-depth-dtype float16``), and memory-mapped
  (``--data-mmap true``: images read from the shards on demand); after ``--batches`` minibatches of 64 (RGB
  and depth gathered as offline training does), its private memory (``RssAnon``: what a second run on the same
  dataset adds), its file-backed resident pages (``RssFile``: the page cache it shares), its peak RSS, the
  bytes its loaded arrays hold, its open time and its median minibatch time (wall; the page cache is warm from
  the earlier processes) — the median of ``--repeats`` processes;
* rounding: the largest and the median change of a depth value;
* effect on a policy: ``--checkpoint``'s plans (one sample, the same diffusion noise for both) of ``--samples``
  states drawn from the dataset, encoded from the float32 depths and from the float16 ones; the plan change of
  the first metre (the part the tracker executes) and of all 24 waypoints, median and max [m], beside the same
  policy's plan change between two noise draws (how much a plan varies anyway).

The dataset must exist: ``benchmarks/recipe_cpu_small_v2.py --stage data/recovery`` writes the default one.
The machine's other jobs change the timings, not the memory or the rounding.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


MODES = {"float32": ("float32", False), "float16": ("float16", False), "mmap": ("float32", True)}


def _status_gib(key: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 2 ** 20
    return float("nan")


def _load_once(data: str, mode: str, batches: int) -> dict:
    import numpy as np

    from navol.train.dataset import ExpertDataset
    from navol.train.dataset_batcher import DatasetBatcher
    t0 = time.perf_counter()
    ds = ExpertDataset(data, *MODES[mode])
    seconds = time.perf_counter() - t0
    held = sum(a.nbytes for a in ds.arrays.values() if isinstance(a, np.ndarray))
    batcher, rng, times = DatasetBatcher(ds, 1), np.random.default_rng(0), []
    for _ in range(batches):
        idx = rng.integers(0, len(ds), 64)
        t = time.perf_counter()
        batcher(idx, rng)
        times.append(time.perf_counter() - t)
    return {"open_s": seconds, "minibatch_ms": 1e3 * statistics.median(times), "held_gib": held / 2 ** 30,
            "rss_anon_gib": _status_gib("RssAnon"), "rss_file_gib": _status_gib("RssFile"),
            "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20, "samples": len(ds)}


def _load(data: str, mode: str, repeats: int, batches: int) -> dict:
    """Median of ``repeats`` fresh-process opens."""
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, __file__, "--child", mode, "--data", data, "--batches", str(batches)],
                             check=True, capture_output=True, text=True).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def _plans(policy, data, idx, depth, seed: int):
    """(B, 24, 3) plans of samples ``idx`` from ``depth`` (their depth images), noise seeded by ``seed``."""
    import numpy as np
    import torch

    from navol.train.dataset_batcher import DatasetBatcher
    frames = DatasetBatcher(data, policy.cfg.memory_size, "cpu", policy.cfg.memory_stride).frames(idx)
    with torch.no_grad():
        tokens = policy.encode_sequence(torch.as_tensor(frames), torch.as_tensor(np.asarray(depth, np.float32)))
        goal = policy.goal_features({"goal": data.arrays["goal"][idx]})
        g = torch.Generator().manual_seed(seed)
        return policy.sample(tokens, goal, 1, generator=g)[:, 0].numpy()


def _near(plans, other, near: float = 1.0):
    """Per state: the largest xy change among the waypoints within ``near`` m of the robot [m], and over all."""
    import numpy as np
    d = np.linalg.norm(plans[..., :2] - other[..., :2], axis=-1)              # (B, K)
    within = np.linalg.norm(plans[..., :2], axis=-1) <= near
    return np.where(within, d, 0.0).max(axis=1), d.max(axis=1)


def _effect(data_dir: str, checkpoint: str, samples: int) -> dict:
    import numpy as np
    import torch

    from navol.policy.checkpoint import load_checkpoint
    from navol.train.dataset import ExpertDataset
    torch.set_num_threads(1)
    data = ExpertDataset(data_dir)
    policy, _ = load_checkpoint(checkpoint)
    policy.eval()
    idx = np.sort(np.random.default_rng(0).choice(len(data), size=min(samples, len(data)), replace=False))
    full = data.arrays["depth"][idx]
    half = full.astype(np.float16).astype(np.float32)
    err = np.abs(half - full)
    base = _plans(policy, data, idx, full, 0)
    near16, all16 = _near(base, _plans(policy, data, idx, half, 0))
    near_noise, all_noise = _near(base, _plans(policy, data, idx, full, 1))
    q = lambda x: {"median_m": float(np.median(x)), "max_m": float(np.max(x))}
    return {"states": int(len(idx)), "depth_rounding": {"max_m": float(err.max()), "median_m": float(np.median(err))},
            "float16_vs_float32": {"first_metre": q(near16), "all_waypoints": q(all16)},
            "noise_seed_1_vs_0": {"first_metre": q(near_noise), "all_waypoints": q(all_noise)}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(ROOT / "runs/cpu-small-v2/data/recovery"))
    ap.add_argument("--checkpoint", default=str(ROOT / "checkpoints/cpu-small-v2"))
    ap.add_argument("--samples", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batches", type=int, default=200)
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_load_once(args.data, args.child, args.batches)))
        return
    if not (Path(args.data) / "manifest.json").is_file():
        sys.exit(f"{args.data}: no dataset there; `benchmarks/recipe_cpu_small_v2.py --stage data/recovery` "
                 "writes the default one")
    loads = {m: _load(args.data, m, args.repeats, args.batches) for m in MODES}
    ratio = lambda m, k: loads[m][k] / loads["float32"][k]
    out = {"data": args.data, "checkpoint": args.checkpoint, "open": loads,
           "private_memory_ratio_over_float32": {m: ratio(m, "rss_anon_gib") for m in ("float16", "mmap")},
           "minibatch_time_ratio_over_float32": {m: ratio(m, "minibatch_ms") for m in ("float16", "mmap")},
           **_effect(args.data, args.checkpoint, args.samples)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
