"""Paired bootstrap of collisions per episode between two result CSVs of `navol bench eval`.

Run: ``.venv/bin/python benchmarks/paired_collisions.py A.csv B.csv`` — prints mean collisions
per episode of each and the paired difference A - B with a 95 % percentile bootstrap CI
(episodes matched by scene + episode id, 2000 resamples, seed 0).
"""

from __future__ import annotations

import csv
import sys

import numpy as np


def main(a_path: str, b_path: str) -> int:
    a = {(r["scene"], r["episode_id"]): float(r["collisions"]) for r in csv.DictReader(open(a_path))}
    b = {(r["scene"], r["episode_id"]): float(r["collisions"]) for r in csv.DictReader(open(b_path))}
    keys = sorted(set(a) & set(b))
    if len(keys) != len(a) or len(keys) != len(b):
        raise SystemExit(f"episode sets differ: {len(a)} vs {len(b)} records, {len(keys)} shared")
    d = np.array([a[k] - b[k] for k in keys])
    rng = np.random.default_rng(0)
    boot = d[rng.integers(0, len(d), (2000, len(d)))].mean(1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    print(f"{len(keys)} paired episodes: A {np.mean([a[k] for k in keys]):.1f}, B {np.mean([b[k] for k in keys]):.1f} "
          f"collisions/episode; A - B = {d.mean():.1f} [{lo:.1f}, {hi:.1f}] (95 % bootstrap CI)")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
