"""Training benchmarks: rollout env-steps/s, update samples/s, peak memory, time per phase, torchrun.

Run: ``.venv/bin/python benchmarks/train.py [rollout|torchrun|all] [--quick] [--torch-threads 1]
[--rollout-sampler ddim --rollout-steps 5]``.

* ``rollout``: the cpu-small online loop (real NavEnv on generated scenes, cpu-small
  NavPolicy, one sample per env-step as NavOL's rollouts) at N = 16 and 64: env-steps/s
  with everything included (policy encode + sample, render, expert labels, MPC, robot,
  episode resets, storage), the split by phase, update samples/s on the collected
  buffer, the buffer's size and the process's peak RSS.
* ``torchrun``: the same loop as a CLI run, 1 process with N envs vs ``torchrun
  --nproc_per_node=2`` with N/2 envs per rank (same total), iterations/s and speed-up.

The 2-core machine is shared with other jobs, so absolute figures are noisy: every
figure is the median of repeats, and ratios are measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _trainer(num_envs: int, num_steps: int, num_scenes: int = 4, sampler: str = "ddpm", steps: int = 0):
    import torch

    from navol.train.config import OnlineConfig, SceneSetConfig
    from navol.train.env_setup import env_factory
    from navol.train.policy_init import build_policy
    from navol.train.online import OnlineTrainer
    cfg = dataclasses.replace(OnlineConfig(), num_envs=num_envs, num_steps=num_steps, epochs=1, batch_size=128,
                              rho=0.8, rollout_samples=1, rollout_sampler=sampler, rollout_steps=steps,
                              scenes=SceneSetConfig(num_scenes=num_scenes, scenes_per_build=num_scenes))
    torch.manual_seed(0)
    tr = OnlineTrainer(cfg, build_policy(cfg.policy_preset), env_factory(cfg), progress=False)
    tr._build_env()
    return tr


def bench_rollout(sizes: list[int], steps: int, repeats: int, sampler: str = "ddpm", denoise: int = 0) -> None:
    print(f"## rollout + update, cpu-small, one sample per env-step ({sampler}, "
          f"{denoise or 'default'} denoising steps), T = {steps} (median of {repeats})")
    print("| N | env-steps/s | act ms/step | env ms/step | store+episode ms/step | update samples/s | buffer MB |")
    print("|---|---|---|---|---|---|---|")
    for n in sizes:
        tr = _trainer(n, steps, sampler=sampler, steps=denoise)
        tr.worker.collect(2)  # warm-up (first calls build kernels and caches)
        tr.storage.clear()
        sps, phases, ups = [], [], []
        for _ in range(repeats):
            st = tr.worker.collect(steps)
            sps.append(st.env_steps / st.seconds)
            phases.append({k: v / steps * 1e3 for k, v in st.phase_seconds.items()})
            m = tr.learner.update(tr.storage, 128, 1, tr.rngs.order, tr.rngs.noise)
            ups.append(m["samples_per_s"])
            tr.storage.clear()
        med = lambda k: statistics.median(p.get(k, 0.0) for p in phases)
        print(f"| {n} | {statistics.median(sps):.1f} | {med('act'):.1f} | {med('env'):.1f} | "
              f"{med('store') + med('episode'):.1f} | {statistics.median(ups):.0f} | "
              f"{tr.storage.spec.total_bytes() / 1e6:.1f} |")
        tr.env.close()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS of this process: {rss:.0f} MB")


def _cli_run(root: Path, name: str, nproc: int, num_envs: int, iterations: int, threads: int,
             extra: list[str]) -> dict:
    args = [*extra, "--iterations", str(iterations), "--num-envs", str(num_envs), "--num-steps", "16", "--epochs", "1",
            "--batch-size", "128", "--checkpoint-every", "1000", "--scenes.num-scenes", "4",
            "--scenes.scenes-per-build", "2", "--torch-threads", str(threads), "--run-root", str(root),
            "--run-name", name, "--no-progress"]
    if nproc == 1:
        cmd = [sys.executable, "-m", "navol.cli", "train", "online", *args]
    else:
        torchrun = str(Path(sys.executable).with_name("torchrun"))
        cmd = [torchrun, "--standalone", f"--nproc_per_node={nproc}", "-m", "navol.cli", "train", "online", *args]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    rows = [json.loads(x) for x in (root / name / "metrics.jsonl").read_text().splitlines()]
    later = rows[1:] or rows  # the first iteration includes warm-up
    it_s = [r["time/rollout"] + r["time/update"] for r in later]
    return {"wall": wall, "iter_s": statistics.median(it_s),
            "sps": statistics.median(r["rollout/sps"] for r in later),
            "ups": statistics.median(r["train/samples_per_s"] for r in later)}


def bench_torchrun(total_envs: int, iterations: int, two_threads: bool, extra: list[str]) -> None:
    print(f"\n## torchrun: {total_envs} envs in total, T = 16, {iterations} iterations (medians after the first)"
          + (f", {' '.join(extra)}" if extra else ""))
    print("| processes x torch threads | envs per rank | s / iteration | env-steps/s | update samples/s | wall s |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        base = None
        layouts = ((1, 1), (1, 2), (2, 1)) if two_threads else ((1, 1), (2, 1))
        for nproc, threads in layouts:
            r = _cli_run(Path(d), f"p{nproc}t{threads}", nproc, total_envs // nproc, iterations, threads, extra)
            base = base or r
            print(f"| {nproc} x {threads} | {total_envs // nproc} | {r['iter_s']:.2f} | {r['sps']:.1f} | "
                  f"{r['ups']:.0f} | {r['wall']:.0f} |")
            if nproc == 2:
                print(f"\nspeed-up of 2 processes over 1 process x 1 thread (s / iteration): "
                      f"{base['iter_s'] / r['iter_s']:.2f}x")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", default="all", choices=("rollout", "torchrun", "all"))
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--rollout-sampler", default="ddpm", choices=("ddpm", "ddim"), help="action sampler of rollouts")
    ap.add_argument("--rollout-steps", type=int, default=0, help="denoising steps of rollouts (0 = the policy's default)")
    ap.add_argument("--torch-threads", type=int, default=1,
                    help="torch threads in this process (1: the shared 2-core machine is much faster so)")
    a = ap.parse_args()
    import logging

    import torch
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(a.torch_threads)
    print(f"torch threads {torch.get_num_threads()}, {os.cpu_count()} CPUs (shared: figures are medians)\n")
    if a.what in ("rollout", "all"):
        bench_rollout([16, 64], steps=8 if a.quick else 16, repeats=2 if a.quick else 3, sampler=a.rollout_sampler,
                      denoise=a.rollout_steps)
    if a.what in ("torchrun", "all"):
        extra = [] if a.rollout_sampler == "ddpm" and not a.rollout_steps else \
            ["--rollout-sampler", a.rollout_sampler, "--rollout-steps", str(a.rollout_steps)]
        bench_torchrun(32 if a.quick else 64, iterations=2 if a.quick else 4, two_threads=not a.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
