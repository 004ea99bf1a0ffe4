"""Paired bootstrap of collisions per episode between two result CSVs of `navol bench eval`.

Run: ``.venv/bin/python benchmarks/paired_collisions.py A.csv B.csv`` — prints mean collisions
per episode of each and the paired difference **B − A** (the same sign as ``navol bench
compare A B``), spelled with the agent names, with a 95 % percentile bootstrap CI (episodes
matched by scene + episode id, 2000 resamples, seed 0, not stratified by scene).
``benchmarks/learning_check.py`` computes the same difference with the scene-stratified
bootstrap of ``navol bench compare`` and stores it in its summary.
"""

from __future__ import annotations

import csv
import sys

import numpy as np


def _read(path: str) -> tuple[str, dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise SystemExit(f"{path}: no records")
    return rows[0].get("agent") or path, {(r["scene"], r["episode_id"]): float(r["collisions"]) for r in rows}


def main(a_path: str, b_path: str) -> int:
    name_a, a = _read(a_path)
    name_b, b = _read(b_path)
    keys = sorted(set(a) & set(b))
    if len(keys) != len(a) or len(keys) != len(b):
        raise SystemExit(f"episode sets differ: {len(a)} vs {len(b)} records, {len(keys)} shared")
    d = np.array([b[k] - a[k] for k in keys])
    rng = np.random.default_rng(0)
    boot = d[rng.integers(0, len(d), (2000, len(d)))].mean(1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    print(f"{len(keys)} paired episodes: {name_a} {np.mean([a[k] for k in keys]):.1f}, {name_b} "
          f"{np.mean([b[k] for k in keys]):.1f} collisions/episode; {name_b} − {name_a} = {d.mean():+.1f} "
          f"[{lo:+.1f}, {hi:+.1f}] (95 % bootstrap CI)")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    sys.exit(main(*sys.argv[1:3]))
