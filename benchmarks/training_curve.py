"""SR of intermediate checkpoints vs training minutes (for docs/policy_results.md).

    python benchmarks/training_curve.py --run runs/cpu-small-v1/online --stage online \
        --offset-minutes 25 --every 40 --episodes-per-scene 12 --out results/cpu-small-v1/curve.csv

Evaluates the checkpoints ``iter-*`` of a training run (every ``--every``-th step or
iteration, plus the last) on the first ``--episodes-per-scene`` episodes of every scene
of the benchmark at its own time cap (the same episodes for every checkpoint), and
appends ``minutes,stage,checkpoint,episodes,success,spl`` rows to ``--out``. Minutes are
the run's ``time/elapsed_s`` at that checkpoint (from its metrics.jsonl) plus
``--offset-minutes`` (the training time of earlier stages). Rows already in the file
are skipped, so the script resumes.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path

import numpy as np


def _elapsed(run: Path) -> dict[int, float]:
    out: dict[int, float] = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if "time/elapsed_s" in row:
            out[int(row["step"])] = float(row["time/elapsed_s"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True, help="training run directory (checkpoints/, metrics.jsonl)")
    ap.add_argument("--stage", required=True, help="label of this run in the curve")
    ap.add_argument("--offset-minutes", type=float, default=0.0)
    ap.add_argument("--every", type=int, default=1, help="evaluate every this many steps/iterations")
    ap.add_argument("--benchmark", default="benchmarks/navol-procedural-v1")
    ap.add_argument("--episodes-per-scene", type=int, default=12)
    ap.add_argument("--num-envs", type=int, default=48)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    import torch
    torch.set_num_threads(1)
    from navol.bench.benchmark import Benchmark
    from navol.bench.evaluator import EvalConfig, Evaluator

    run, out = Path(args.run), Path(args.out)
    done = set()
    if out.exists():
        done = {(r["stage"], r["checkpoint"]) for r in csv.DictReader(out.open())}
    elapsed = _elapsed(run)
    cks = sorted((run / "checkpoints").glob("iter-*"))
    pick = [c for c in cks if int(c.name.split("-")[1]) % args.every == 0] + cks[-1:]
    bench = Benchmark(args.benchmark)
    cfg = EvalConfig(num_envs=args.num_envs, episodes_per_scene=args.episodes_per_scene, keep_trajectories=False)
    with Evaluator(bench, cfg) as ev:  # one env (scene builds) for every checkpoint
        for ck in dict.fromkeys(pick):
            _evaluate_checkpoint(ev, bench, ck, args, done, elapsed, out)
    return 0


def _evaluate_checkpoint(ev, bench, ck: Path, args, done: set, elapsed: dict, out: Path) -> None:
    """Evaluate one checkpoint (unless done) and append its row to ``out``."""
    from navol.bench.registry import make_agent

    step = int(ck.name.split("-")[1])
    if (args.stage, ck.name) in done or step not in elapsed:
        return
    res = ev.run(make_agent(f"policy:{ck}", bench.manifest, 0), ck.name, progress=False)
    row = {"minutes": round(args.offset_minutes + elapsed[step] / 60, 2), "stage": args.stage,
           "checkpoint": ck.name, "episodes": len(res.records),
           "success": float(np.mean([r.success for r in res.records])),
           "spl": float(np.mean([r.spl for r in res.records]))}
    new = not out.exists()
    with out.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
    logging.info("%s", row)


if __name__ == "__main__":
    raise SystemExit(main())
