"""Evaluation throughput: one process against ``--workers W`` on the same episodes, same run.

Run: ``.venv/bin/python benchmarks/eval_workers.py [--agent SPEC] [--episodes-per-scene 25]
[--workers 1,2] [--num-envs 64] [--json out.json]``.

Each layout is one ``navol bench eval`` call (a fresh process, as a user runs it) on the
first ``--episodes-per-scene`` episodes of every scene of ``benchmarks/navol-procedural-v1``;
layouts run one after the other, so take the figures on a quiet machine (the load average
is printed). Printed per layout: episodes/min, env-steps/s, the ratio to the first layout,
the slowest worker's wall time, the idle-env fraction and the SR with its 95 % CI (a policy's
noise is drawn per batch, so its records differ between layouts in the bits, not in law).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(agent: str, workers: int, args, out: Path) -> dict:
    navol = str(Path(sys.executable).with_name("navol"))
    cmd = [navol, "-q", "bench", "eval", "--agent", agent, "--name", "agent", "--benchmark", args.benchmark,
           "--num-envs", str(args.num_envs), "--episodes-per-scene", str(args.episodes_per_scene),
           "--keep-trajectories", "false", "--workers", str(workers), "--out", str(out)]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    res = json.loads((out / "agent.json").read_text())
    meta, recs = res["meta"], res["records"]
    sr = [float(r["success"]) for r in recs]
    return {"workers": workers, "command": " ".join(cmd[1:]), "episodes": len(recs),
            "episodes_per_minute": meta["episodes_per_minute"], "env_steps_per_second": meta["env_steps_per_second"],
            "wall_seconds": meta["wall_seconds"], "idle_env_fraction": meta["idle_env_fraction"],
            "sr": 100.0 * sum(sr) / len(sr), "sr_ci": _ci(sr)}


def _ci(x: list[float], resamples: int = 2000) -> tuple[float, float]:
    import numpy as np

    a = np.asarray(x)
    rng = np.random.default_rng(0)
    means = a[rng.integers(0, len(a), (resamples, len(a)))].mean(axis=1)
    return float(100 * np.quantile(means, 0.025)), float(100 * np.quantile(means, 0.975))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", default="policy:checkpoints/cpu-small-v1", help="agent spec, as for navol bench eval")
    ap.add_argument("--benchmark", default="benchmarks/navol-procedural-v1", help="benchmark directory")
    ap.add_argument("--episodes-per-scene", type=int, default=25, help="first K episodes of each scene")
    ap.add_argument("--num-envs", type=int, default=64, help="envs in all (split between workers)")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts; the first is the baseline")
    ap.add_argument("--json", default=None, help="also write the rows here")
    a = ap.parse_args()
    layouts = [int(w) for w in a.workers.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for w in layouts:
            rows.append(_run(a.agent, w, a, Path(d) / f"w{w}"))
    load = os.getloadavg()[0]
    print(f"{a.agent}, {rows[0]['episodes']} episodes, N = {a.num_envs} in all, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} at the end\n")
    print("| workers | episodes/min | env-steps/s | × first | wall s | idle envs | SR % [95 % CI] |")
    print("|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['workers']} | {r['episodes_per_minute']:.1f} | {r['env_steps_per_second']:.0f} | "
              f"{r['episodes_per_minute'] / rows[0]['episodes_per_minute']:.2f} | {r['wall_seconds']:.0f} | "
              f"{100 * r['idle_env_fraction']:.1f} % | {r['sr']:.1f} [{r['sr_ci'][0]:.1f}, {r['sr_ci'][1]:.1f}] |")
    if a.json:
        Path(a.json).write_text(json.dumps({"agent": a.agent, "load_average": load, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
