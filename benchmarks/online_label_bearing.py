"""How often does the expert label a state visited online with a plan behind the robot?

    python benchmarks/online_label_bearing.py --checkpoint results/reproduce/O/seed-0/checkpoint \
        --envs 16 --steps 300 --out results/diagnostics/online_label_bearing.json

The benchmark's MPC tracker does not turn a standing robot toward a plan that starts 120° or
more off its heading (``benchmarks/contact_recovery.py``), so such a label, imitated, teaches a
plan the robot does not execute. DART data almost never contains one (the expert drives it, with
heading noise up to 45°). This script drives a checkpoint in the training pool (procedural seeds
below the benchmark's reserved range, ``navol.train.env_setup.training_pool_env``) the way an
online rollout does — the policy's plan executed with probability ``--rho`` per episode (NavOL's
``ExecutionMixer``), else the expert's label — and reports, over the visited states with a valid label, the share whose label starts
more than 90°, 105° and 120° off the heading (the bearing 0.5 m along it,
:func:`navol.nav.bearing_limit.label_bearing`), overall and in states where the robot collided;
``--rho 0`` gives the expert's own states as the reference. The same shares are given for the
DART datasets named by ``--data``. Policy sampling: 1 sample, no ranking (as the rollouts).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch


def _shares(deg: np.ndarray) -> dict:
    return {"labels": int(deg.size), **{f"over_{t}deg": float(np.mean(deg > t)) if deg.size else float("nan")
                                        for t in (90, 105, 120)}}


def drive(checkpoint: str, envs: int, steps: int, rho: float, seed: int) -> dict:
    """Label bearings [deg] on the states a rollout visits (see the module doc)."""
    from navol.bench.registry import PolicyAgent
    from navol.nav.bearing_limit import label_bearing
    from navol.policy.checkpoint import load_checkpoint
    from navol.train.env_setup import training_pool_env
    from navol.train.mixer import ExecutionMixer

    policy, _ = load_checkpoint(checkpoint)
    agent = PolicyAgent(policy.eval(), seed, num_samples=1, rank=False)
    env = training_pool_env(envs, max_time=40.0)
    obs = env.reset(seed)
    info = env.last_info
    mixer = ExecutionMixer(rho, "episode", envs, np.random.default_rng(seed))
    agent.reset(np.arange(envs))
    deg, hit = [], []
    for _ in range(steps):
        valid = np.asarray(info["expert"]["valid"], bool)
        labels = np.asarray(info["expert"]["waypoints"], np.float32)
        deg.append(np.degrees(np.abs(label_bearing(labels[valid]))))
        hit.append(np.asarray(info.get("collided", np.zeros(envs, bool)), bool)[valid])
        plan = agent.act(obs) if rho > 0 else labels
        own = mixer.choose()
        actions = np.where((own | ~valid)[:, None, None], plan, labels)
        obs, _r, term, trunc, info = env.step(actions)
        done = np.asarray(term | trunc, bool)
        if done.any():
            agent.reset(np.flatnonzero(done))
            mixer.episodes_started(np.flatnonzero(done))
    d, h = np.concatenate(deg), np.concatenate(hit)
    return {"all": _shares(d), "colliding": _shares(d[h])}


def dataset_shares(path: str) -> dict:
    """The same shares over a DART dataset's valid labels."""
    from navol.nav.bearing_limit import label_bearing

    deg = []
    for f in sorted(Path(path).glob("shard-*.npz")):
        with np.load(f) as z:
            deg.append(np.degrees(np.abs(label_bearing(z["expert"][z["valid"]]))))
    return _shares(np.concatenate(deg) if deg else np.zeros(0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="policy checkpoint that drives the rollouts")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=300, help="control steps (0.15 s each) of every env")
    ap.add_argument("--rho", type=float, nargs="+", default=[0.8, 0.0],
                    help="probabilities that the policy's plan is executed (0 = the expert drives) [0.8 0]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", nargs="*", default=[], help="DART dataset directories to compare with")
    ap.add_argument("--out", default="results/diagnostics/online_label_bearing.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    out = {"args": vars(args), "rollouts": {}, "datasets": {}}
    for rho in args.rho:
        out["rollouts"][f"rho={rho:g}"] = r = drive(args.checkpoint, args.envs, args.steps, rho, args.seed)
        print(f"rho {rho:g}:", json.dumps(r), flush=True)
    for d in args.data:
        out["datasets"][d] = s = dataset_shares(d)
        print(f"{d}:", json.dumps(s), flush=True)
    out["seconds"] = time.perf_counter() - t0
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path} ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
