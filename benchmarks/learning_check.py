"""The learning check: online imitation (NavOL) vs continued offline training, same prior, same compute.

Run: ``.venv/bin/python benchmarks/learning_check.py --workdir runs/learning-check
[--minutes-per-arm 30] [--episodes-per-scene 40] [--quick]``. Rewrite only the tables of
``docs/learning_check.md`` from stored results, running nothing:
``.venv/bin/python benchmarks/learning_check.py --docs-from docs/learning_check_summary.json``.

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
   scenes, 64 x 64 images as in training), ``navol bench compare offline online``
   (paired difference online − offline, bootstrap 95 % CI);
6. the per-episode CSVs are copied to ``results/learning-check/`` (``--results``);
   learning curves (PNG) from both runs' ``metrics.jsonl``, the summary
   (``learning_check_summary.json``) and the tables of ``learning_check.md``
   (:mod:`learning_check_docs`) are written to ``docs/`` (``--docs``).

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


def start(cmd: list[str], log: Path) -> subprocess.Popen:
    """Start a command in the background (output to ``log``), torch single-threaded."""
    print("$", " ".join(shlex.quote(c) for c in cmd), flush=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # torch single-threaded (evaluation too)
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT, cwd=ROOT, env=env)


def wait(proc: subprocess.Popen) -> None:
    """Wait for ``proc``; a failure stops the script with the command's exit code."""
    if proc.wait() != 0:
        raise SystemExit(f"command failed with exit code {proc.returncode}: {' '.join(map(str, proc.args))}")


def sh(cmd: list[str], log: Path) -> float:
    """Run a command (output to ``log``); returns its wall time in seconds."""
    t0 = time.perf_counter()
    wait(start(cmd, log))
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


def eval_cmd(work: Path, label: str, ckpt: Path, episodes: int, max_seconds: float = 0.0) -> list[str]:
    return [*NAVOL, "-q", "bench", "eval", "--agent", f"policy:{ckpt}", "--name", label,
            "--benchmark", str(ROOT / "benchmarks" / "navol-procedural-v1"), "--out", str(work / "eval"),
            "--width", "64", "--height", "64", "--episodes-per-scene", str(episodes), "--num-envs", "32",
            "--max-seconds", str(max_seconds)]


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


def online_cmd(work: Path, prior: Path, minutes: float) -> list[str]:
    return [*NAVOL, "train", "online", "--init", str(prior), "--time-limit-min", str(minutes),
            "--iterations", "100000", "--checkpoint-every", "10", "--run-root", str(work),
            "--run-name", "online", "--seed", "1", "--no-progress", *COMMON_ENV]


def offline_cmd(work: Path, prior: Path, minutes: float) -> list[str]:
    return [*NAVOL, "train", "offline", "--init", str(prior), "--data", f"{work / 'd0'},{work / 'd1'}",
            "--time-limit-min", f"{minutes:.3f}", "--steps", "10000000", "--checkpoint-every", "1000",
            "--finetune-encoder", "false", "--run-root", str(work), "--run-name", "offline", "--seed", "1",
            "--no-progress", "--torch-threads", "1"]


def run_arms(work: Path, prior: Path, minutes: float, d_steps: int, envs: int, parallel: bool) -> dict:
    """Both arms from ``prior`` with ``minutes`` of wall time each (offline's data collection included).

    ``parallel``: the arms run side by side, one single-threaded process each (one core each on
    a 2-core machine), so they see the same machine conditions; else one after the other.
    """
    timing = {}
    t0 = time.perf_counter()
    on = start(online_cmd(work, prior, minutes), work / "online.log")
    if not parallel:
        wait(on)
        timing["online"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    t_d1 = timing["collect_d1"] = collect(work, "d1", d_steps, seed=1, envs=envs)
    left = max(minutes - t_d1 / 60.0, 0.5)
    wait(start(offline_cmd(work, prior, left), work / "offline.log"))
    timing["offline"] = time.perf_counter() - t1
    if parallel:
        wait(on)
        timing["online"] = time.perf_counter() - t0
    return timing


def run_evals(work: Path, ckpts: dict[str, Path], episodes: int, max_seconds: float, parallel: bool) -> dict:
    """``navol bench eval`` of each checkpoint on the same held-out episodes; returns CSV paths."""
    procs = {}
    for name, ck in ckpts.items():
        procs[name] = start(eval_cmd(work, name, ck, episodes, max_seconds), work / f"eval-{name}.log")
        if not parallel:
            wait(procs[name])
    for p in procs.values():
        wait(p)
    return {name: work / "eval" / f"{name}.csv" for name in ckpts}


def _last_step(run: Path) -> int | None:
    rows = [x for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    return int(json.loads(rows[-1])["step"]) if rows else None


def write_outputs(a: argparse.Namespace, work: Path, results: dict, cmp_json: Path, timing: dict,
                  facts: dict) -> None:
    """Copy the CSVs to ``--results``, write the curves, the summary and the tables of the doc."""
    import shutil

    from learning_check_docs import arm_stats, paired_collisions, write_docs

    res_dir = Path(a.results)
    res_dir.mkdir(parents=True, exist_ok=True)
    for name, csv_path in results.items():
        shutil.copy2(csv_path, res_dir / f"{name}.csv")
    docs = Path(a.docs)
    docs.mkdir(parents=True, exist_ok=True)
    png = docs / "learning_check_curves.png"
    curves({"online": work / "online", "offline": work / "offline"}, png)
    summary = {**facts, "parallel": a.parallel, "argv": sys.argv[1:], "timing_s": timing,
               "compare": json.loads(cmp_json.read_text()), "curves": str(png),
               "arms": {k: arm_stats(p) for k, p in results.items()},
               "paired_collisions": paired_collisions(results["offline"], results["online"]),
               "last_step": {k: _last_step(work / k) for k in ("online", "offline")},
               "eval_logs": {k: (work / f"eval-{k}.log").read_text().strip().splitlines()[-3:] for k in results}}
    text = json.dumps(summary, indent=1)
    (work / "summary.json").write_text(text)
    (docs / "learning_check_summary.json").write_text(text)
    write_docs(docs / "learning_check.md", docs / "learning_check_summary.json", res_dir)
    print(text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workdir", default="runs/learning-check")
    ap.add_argument("--minutes-per-arm", type=float, default=30.0)
    ap.add_argument("--prior-steps", type=int, default=3000)
    ap.add_argument("--episodes-per-scene", type=int, default=40, help="held-out episodes per scene (8 scenes)")
    ap.add_argument("--docs", default="docs", help="where the PNG, the summary and learning_check.md go")
    ap.add_argument("--results", default=str(ROOT / "results" / "learning-check"),
                    help="where the per-episode result CSVs are copied (committed, so the tables can be rewritten)")
    ap.add_argument("--docs-from", default=None, metavar="SUMMARY_JSON",
                    help="run nothing: rewrite the tables of DOCS/learning_check.md from this stored summary "
                         "(and the CSVs in --results, when there)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: minutes, not hours")
    ap.add_argument("--parallel", action="store_true",
                    help="run the two arms (and the evaluations) side by side, one core each")
    ap.add_argument("--d0-steps", type=int, default=400, help="steps x envs of expert data per collection")
    ap.add_argument("--envs", type=int, default=16, help="envs of each expert data collection")
    ap.add_argument("--no-eval-prior", dest="eval_prior", action="store_false",
                    help="evaluate only the two arms, not the shared prior")
    ap.add_argument("--max-seconds", type=float, default=0.0, help="evaluation episode time limit (0 = manifest)")
    a = ap.parse_args()
    if a.docs_from:
        from learning_check_docs import write_docs
        print(write_docs(Path(a.docs) / "learning_check.md", Path(a.docs_from), Path(a.results)))
        return 0
    work = Path(a.workdir).resolve()
    work.mkdir(parents=True, exist_ok=True)
    minutes, prior_steps, episodes = a.minutes_per_arm, a.prior_steps, a.episodes_per_scene
    d0_steps, envs = a.d0_steps, a.envs
    if a.quick:
        minutes, prior_steps, episodes, d0_steps, envs = 1.0, 20, 2, 10, 4

    timing = {"collect_d0": collect(work, "d0", d0_steps, seed=0, envs=envs)}
    timing["prior"] = sh([*NAVOL, "train", "offline", "--data", str(work / "d0"), "--steps", str(prior_steps),
                          "--run-root", str(work), "--run-name", "prior", "--no-progress", "--torch-threads", "1"],
                         work / "prior.log")
    prior = latest_checkpoint(work / "prior")

    timing.update(run_arms(work, prior, minutes, d0_steps, envs, a.parallel))
    ckpts = {"prior": prior} if a.eval_prior else {}
    ckpts.update(online=latest_checkpoint(work / "online"), offline=latest_checkpoint(work / "offline"))
    t0 = time.perf_counter()
    results = run_evals(work, ckpts, episodes, 8.0 if a.quick else a.max_seconds, a.parallel)
    timing["eval"] = time.perf_counter() - t0
    cmp_json = work / "online_vs_offline.json"
    sh([*NAVOL, "bench", "compare", str(results["offline"]), str(results["online"]), "--json", str(cmp_json)],
       work / "compare.log")
    write_outputs(a, work, results, cmp_json, timing, {"minutes_per_arm": minutes, "prior_steps": prior_steps,
                                                       "episodes": 8 * episodes})
    return 0


if __name__ == "__main__":
    sys.exit(main())
