"""The learning check: online imitation (NavOL) vs continued offline training, same prior, same compute.

Run: ``.venv/bin/python benchmarks/learning_check.py --workdir runs/learning-check
[--minutes-per-arm 30] [--episodes-per-scene 40] [--quick]``.

Steps, each a ``navol`` command a user could type (printed as it runs):

1. ``navol data collect`` — expert data D0 on the training pool (cluttered + mixed
   scenes, per-episode camera/agent/lighting randomisation, camera shake on: noise in
   execution and observation);
2. ``navol train offline`` — the shared prior P0 on D0;
3. arm **online**: ``navol train online --init P0 --time-limit-min M`` (rho = 0.8 per
   episode, the NavOL setting);
4. arm **offline**: ``navol data collect`` D1 (more expert data, new seed) then
   ``navol train offline --init P0 --data D0,D1`` for the rest of the same M minutes
   (collection time is charged to the arm; the encoder stays frozen as in the online
   arm, so both arms train the same parameters);
5. ``navol bench eval`` of P0 and both arms' final checkpoints on the same held-out
   episodes (``benchmarks/navol-procedural-v1``, first K episodes of each of its 8
   scenes, 64 x 64 images as in training), ``navol bench compare online offline``
   (paired difference, bootstrap 95 % CI);
6. learning curves (PNG) from both runs' ``metrics.jsonl`` and a Markdown summary,
   written to ``docs/`` (``--docs``).

Why this setting: a prototype here found that a memoryless policy with a narrow view
plateaus for both arms because it cannot find doorways it no longer sees. The cpu-small
policy keeps 4 frames of RGB memory, scenes include the cluttered style (obstacles near
paths), and camera shake plus the MPC tracker add execution noise, so states off the
expert's distribution occur and drift can matter. Whether it does is what this measures.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAVOL = [sys.executable, "-m", "navol.cli"]

COMMON_ENV = ["--scenes.num-scenes", "20", "--scenes.style", "mixed", "--scenes.scenes-per-build", "4",
              "--scenes.rotate-every", "5", "--env.robot.shake-height-std", "0.01",
              "--env.robot.shake-pitch-std-deg", "1.0", "--env.robot.shake-yaw-std-deg", "1.0",
              "--torch-threads", "1"]


def sh(cmd: list[str], log: Path) -> float:
    """Run a command (output to ``log``); returns its wall time in seconds."""
    print("$", " ".join(shlex.quote(c) for c in cmd), flush=True)
    t0 = time.perf_counter()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # torch single-threaded (evaluation too)
    with open(log, "w") as f:
        subprocess.run(cmd, check=True, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
    return time.perf_counter() - t0


def latest_checkpoint(run: Path) -> Path:
    cks = sorted((run / "checkpoints").glob("iter-*"))
    if not cks:
        raise SystemExit(f"{run}: no checkpoint written")
    return cks[-1]


def collect(work: Path, name: str, steps: int, seed: int, envs: int) -> float:
    return sh([*NAVOL, "data", "collect", "--out", str(work / name), "--num-envs", str(envs),
               "--num-steps", str(steps), "--seed", str(seed), "--no-progress", *COMMON_ENV],
              work / f"{name}.log")


def evaluate(work: Path, label: str, ckpt: Path, episodes: int, max_seconds: float = 0.0) -> Path:
    out = work / "eval"
    sh([*NAVOL, "-q", "bench", "eval", "--agent", f"policy:{ckpt}", "--name", label,
        "--benchmark", str(ROOT / "benchmarks" / "navol-procedural-v1"), "--out", str(out),
        "--width", "64", "--height", "64", "--episodes-per-scene", str(episodes), "--num-envs", "32",
        "--max-seconds", str(max_seconds)], work / f"eval-{label}.log")
    return out / f"{label}.csv"


def curves(runs: dict[str, Path], out_png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, run in runs.items():
        rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
        minutes = [r.get("time/elapsed_s", float("nan")) / 60 for r in rows]
        ax[0].plot(minutes, [r.get("train/actor", float("nan")) for r in rows], ".-", label=name)
        succ = [(m, r["rollout/success"]) for m, r in zip(minutes, rows) if "rollout/success" in r]
        if succ:
            ax[1].plot(*zip(*succ), ".-", label=f"{name}: rollout success (rho-mixed)")
    ax[0].set(title="actor (DDPM) loss", xlabel="minutes of training (this arm)", yscale="log")
    ax[1].set(title="success of finished training episodes", xlabel="minutes of training", ylim=(0, 1))
    for a in ax:
        a.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workdir", default="runs/learning-check")
    ap.add_argument("--minutes-per-arm", type=float, default=30.0)
    ap.add_argument("--prior-steps", type=int, default=3000)
    ap.add_argument("--episodes-per-scene", type=int, default=40, help="held-out episodes per scene (8 scenes)")
    ap.add_argument("--docs", default="docs", help="where the PNG and the summary go")
    ap.add_argument("--quick", action="store_true", help="a smoke run: minutes, not hours")
    a = ap.parse_args()
    work = Path(a.workdir).resolve()
    work.mkdir(parents=True, exist_ok=True)
    minutes, prior_steps, episodes = a.minutes_per_arm, a.prior_steps, a.episodes_per_scene
    d0_steps, envs = 400, 16
    if a.quick:
        minutes, prior_steps, episodes, d0_steps, envs = 1.0, 20, 2, 10, 4

    timing = {"collect_d0": collect(work, "d0", d0_steps, seed=0, envs=envs)}
    timing["prior"] = sh([*NAVOL, "train", "offline", "--data", str(work / "d0"), "--steps", str(prior_steps),
                          "--run-root", str(work), "--run-name", "prior", "--no-progress", "--torch-threads", "1"],
                         work / "prior.log")
    prior = latest_checkpoint(work / "prior")

    timing["online"] = sh([*NAVOL, "train", "online", "--init", str(prior), "--time-limit-min", str(minutes),
                           "--iterations", "100000", "--checkpoint-every", "10", "--run-root", str(work),
                           "--run-name", "online", "--seed", "1", "--no-progress", *COMMON_ENV], work / "online.log")
    t_d1 = collect(work, "d1", d0_steps, seed=1, envs=envs)
    left = max(minutes - t_d1 / 60.0, 0.5)
    timing["offline"] = t_d1 + sh([*NAVOL, "train", "offline", "--init", str(prior), "--data",
                                   f"{work / 'd0'},{work / 'd1'}", "--time-limit-min", f"{left:.3f}",
                                   "--steps", "10000000", "--checkpoint-every", "1000", "--finetune-encoder", "false",
                                   "--run-root", str(work),
                                   "--run-name", "offline", "--seed", "1", "--no-progress", "--torch-threads", "1"],
                                  work / "offline.log")

    results = {name: evaluate(work, name, ck, episodes, 8.0 if a.quick else 0.0) for name, ck in
               (("prior", prior), ("online", latest_checkpoint(work / "online")),
                ("offline", latest_checkpoint(work / "offline")))}
    cmp_json = work / "online_vs_offline.json"
    sh([*NAVOL, "bench", "compare", str(results["online"]), str(results["offline"]), "--json", str(cmp_json)],
       work / "compare.log")
    docs = Path(a.docs)
    docs.mkdir(parents=True, exist_ok=True)
    png = docs / "learning_check_curves.png"
    curves({"online": work / "online", "offline": work / "offline"}, png)
    summary = {"minutes_per_arm": minutes, "timing_s": timing, "episodes": 8 * episodes,
               "compare": json.loads(cmp_json.read_text()), "curves": str(png),
               "eval_logs": {k: (work / f"eval-{k}.log").read_text().strip().splitlines()[-3:] for k in results}}
    (work / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
