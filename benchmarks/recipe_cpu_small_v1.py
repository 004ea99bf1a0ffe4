"""The recipe that trains ``checkpoints/cpu-small-v1`` from scratch on 2 CPU cores, in resumable stages.

    python benchmarks/recipe_cpu_small_v1.py --stage all          # or one stage name
    python benchmarks/recipe_cpu_small_v1.py --stage online-replay --print   # show the commands, run nothing

Stages (each skips itself when its ``results/cpu-small-v1/<stage>/DONE`` exists; a killed
stage restarts from the previous stage's committed checkpoint, or resumes its own run
directory under ``runs/`` when that is still there):

1. ``heldout`` — a held-out diagnostics set from *training* seeds (scene seeds 500-503,
   episode seed 99; DART noise; 8 s episodes so the states are diverse);
2. ``data`` — DART expert data: 32 envs × 1500 steps on a pool of 40 training scenes
   (8 at a time, rotated), heading noise up to ±45° on the executed trajectory (labels stay
   the clean expert's), start yaw offsets up to ±90°, episodes capped at 40 s;
3. ``prior`` — offline pretraining (encoder trained), NavOL target encoding, executed-window
   loss weight, held-out ``diag/*`` every 200 steps;
4. ``online-frozen`` / ``online-finetune`` / ``online-replay`` — NavOL online imitation from
   the prior (ρ = 0.8 per episode, the expert labels every visited state), with NavOL's
   frozen encoder, with the encoder trained on (raw frames stored and re-encoded; run only
   on its own), or frozen with half of every update replayed from the offline DART data;
   ``diag/*`` every 10 iterations, closed-loop validation ``val/*`` on 16 fixed
   training-pool episodes every 40;
5. ``online-replay-2`` / ``online-replay-2-fixed`` — the replay arm continued from its final
   checkpoint (fresh optimizer, new episodes: ``--seed 1``), with the recipe's randomised
   robot size and camera height / pitch, or with those left at their defaults, which are the
   benchmark's robot and camera (radius 0.25 m, height 0.8 m, camera 0.3 m, pitch 0);
6. ``export`` — the last checkpoint of the path named by ``--ship`` (chosen on closed-loop
   validation in the training scene pool, ``benchmarks/validate_policy.py``), without
   optimizer state, to checkpoints/cpu-small-v1, with ``training.json`` (commands, wall time
   per stage).

Datasets are not committed (1.3 GB); they are regenerated bit-identically from their seeds.
Each stage's artifacts (final checkpoint, metrics.jsonl, the exact command) are copied to
``results/cpu-small-v1/<stage>/`` for committing.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "cpu-small-v1"
WORK = ROOT / "runs" / "cpu-small-v1"
NAVOL = [sys.executable, "-m", "navol.cli"]

#: online arms from the same prior: NavOL's frozen encoder, the encoder trained on as well, or the
#: frozen encoder with half of every update replayed from the offline DART data (DAgger's aggregation)
ONLINE_VARIANTS = ("frozen", "finetune", "replay")
ENV = ["--env.termination.max-time", "40", "--env.randomize.yaw-offset-deg", "90"]
#: the online stages behind each arm that can be shipped (``--ship``), in training order
SHIP_PATHS = {"frozen": ["online-frozen"], "finetune": ["online-finetune"], "replay": ["online-replay"],
              "replay-2": ["online-replay", "online-replay-2"],
              "replay-2-fixed": ["online-replay", "online-replay-2-fixed"]}
FIXED_BODY = ("--env.randomize.agent-size", "false", "--env.randomize.camera-height", "false",
              "--env.randomize.camera-pitch", "false")
POOL = ["--scenes.num-scenes", "40", "--scenes.rotate-every", "4", "--scenes.scenes-per-build", "8"]


def stage_commands(minutes: dict[str, float]) -> dict[str, list[list[str]]]:
    """The commands of every stage (lists of argv)."""
    heldout, data = WORK / "heldout", WORK / "data"
    prior_ck = RESULTS / "prior" / "checkpoint"

    def online(v: str, init: Path, budget: float, name: str, extra: tuple[str, ...] = ()) -> list[str]:
        return NAVOL + ["train", "online", "--init", str(init), "--iterations", "100000",
                        "--time-limit-min", str(budget), "--num-envs", "16",
                        "--finetune-encoder", "true" if v == "finetune" else "false",
                        *(["--replay-data", str(data), "--replay-fraction", "0.5"] if v == "replay" else []),
                        "--critic-weight", "0.002", "--lr", "2e-5", "--keep-rollouts", "3",
                        "--epochs", "1", *POOL, *ENV,
                        "--diag.data", str(heldout), "--diag.every", "10", "--diag.val-every", "40",
                        "--diag.val-envs", "16", "--diag.val-samples", "1",
                        "--checkpoint-every", "10", "--keep-checkpoints", "1000",
                        "--run-root", str(WORK), "--run-name", name, "--no-progress", *extra]
    return {
        "heldout": [NAVOL + ["data", "collect", "--out", str(heldout), "--num-envs", "32", "--num-steps", "120",
                             "--seed", "99", "--noise.max-deg", "45", "--scenes.seed", "500", "--scenes.num-scenes",
                             "4", "--env.termination.max-time", "8", "--env.randomize.yaw-offset-deg", "90",
                             "--no-progress"]],
        "data": [NAVOL + ["data", "collect", "--out", str(data), "--num-envs", "32", "--num-steps", "1500",
                          "--seed", "1", "--noise.max-deg", "45", *POOL, *ENV, "--no-progress"]],
        "prior": [NAVOL + ["train", "offline", "--data", str(data), "--steps", "100000", "--time-limit-min",
                           str(minutes["prior"]), "--batch-size", "64", "--lr", "5e-4", "--critic-weight", "0.002",
                           "--torch-threads", "1",
                           "--checkpoint-every", "250", "--keep-checkpoints", "1000", "--diag.data", str(heldout), "--diag.every", "200",
                           "--run-root", str(WORK), "--run-name", "prior", "--no-progress"]],
        **{f"online-{v}": [online(v, prior_ck, minutes["online"], f"online-{v}")] for v in ONLINE_VARIANTS},
        # the replay arm continued from its own final checkpoint (fresh optimizer, new episodes: seed 1),
        # as it was, or with the rollouts in one embodiment: robot size and camera height / pitch not
        # randomised but left at the defaults (radius 0.25 m, height 0.8 m, camera 0.3 m, pitch 0)
        **{name: [online("replay", RESULTS / "online-replay" / "checkpoint", minutes["online2"], name,
                         ("--seed", "1", *extra))]
           for name, extra in (("online-replay-2", ()), ("online-replay-2-fixed", FIXED_BODY))},
    }


def _latest_checkpoint(run: Path) -> Path:
    cks = sorted((run / "checkpoints").glob("iter-*"))
    if not cks:
        raise SystemExit(f"{run}: no checkpoint written")
    return cks[-1]


def _copy_checkpoint(src: Path, dst: Path, training_state: bool = False) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, ignore=None if training_state else shutil.ignore_patterns("training_state"))


def _finish(stage: str, cmds: list[list[str]], seconds: float) -> None:
    out = RESULTS / stage
    out.mkdir(parents=True, exist_ok=True)
    run = WORK / stage
    if stage == "prior" or stage.startswith("online"):
        _copy_checkpoint(_latest_checkpoint(run), out / "checkpoint")
        shutil.copy(run / "metrics.jsonl", out / "metrics.jsonl")
        shutil.copy(run / "config.json", out / "run_config.json")
    rel = [[str(Path(a).relative_to(ROOT)) if a.startswith(str(ROOT)) else a for a in c] for c in cmds]
    (out / "DONE").write_text(json.dumps({"commands": [" ".join(["navol", *c[3:]]) for c in rel],
                                          "wall_seconds": round(seconds, 1)}, indent=2) + "\n")


def run_stage(stage: str, minutes: dict[str, float], dry: bool, ship: str = "replay-2-fixed", ship_inference: str = "") -> None:
    if (RESULTS / stage / "DONE").exists():
        print(f"[{stage}] done already ({RESULTS / stage / 'DONE'})")
        return
    if stage == "export":
        path = SHIP_PATHS[ship]
        dst, src = ROOT / "checkpoints" / "cpu-small-v1", RESULTS / path[-1] / "checkpoint"
        if not dry:
            _copy_checkpoint(src, dst)
            if ship_inference:  # inference defaults chosen on the training-pool validation
                meta = json.loads((dst / "config.json").read_text())
                for item in ship_inference.split(","):
                    key, _, val = item.partition("=")
                    meta["config"]["inference"][key] = json.loads(val)
                (dst / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
                from navol.policy import load_checkpoint
                load_checkpoint(dst)  # still a valid, strict checkpoint
            done = [json.loads((RESULTS / s / "DONE").read_text()) for s in ("heldout", "data", "prior", *path)]
            (dst / "training.json").write_text(json.dumps({
                "command": f"python benchmarks/recipe_cpu_small_v1.py --stage all --ship {ship}"
                           + (f" --ship-inference {ship_inference}" if ship_inference else ""),
                "stages": done, "wall_minutes": round(sum(d["wall_seconds"] for d in done) / 60, 1),
                "metrics": [f"results/cpu-small-v1/{s}/metrics.jsonl" for s in path]}, indent=2) + "\n")
        print(f"[export] {src} -> {dst}")
        return
    cmds = stage_commands(minutes)[stage]
    t0 = time.time()
    for c in cmds:
        run = WORK / stage
        if (stage == "prior" or stage.startswith("online")) and (run / "checkpoints").is_dir():
            c = NAVOL + ["train", c[4], "--resume", str(run), "--no-progress"]  # continue the killed run
        print(f"[{stage}] {' '.join(c)}", flush=True)
        if not dry:
            subprocess.run(c, check=True, cwd=ROOT)
    if not dry:
        _finish(stage, cmds, time.time() - t0)


def main(argv: list[str] | None = None) -> int:
    stages = ["heldout", "data", "prior", *(f"online-{v}" for v in ONLINE_VARIANTS), "online-replay-2",
              "online-replay-2-fixed", "export"]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stage", default="all", choices=["all", *stages])
    ap.add_argument("--prior-minutes", type=float, default=25.0, help="wall-time budget of the prior stage")
    ap.add_argument("--online-minutes", type=float, default=45.0, help="wall-time budget of each online stage from the prior")
    ap.add_argument("--online2-minutes", type=float, default=50.0, help="wall-time budget of each online-replay-2 arm")
    ap.add_argument("--ship", default="replay-2-fixed", choices=list(SHIP_PATHS),
                    help="online path exported to checkpoints/cpu-small-v1 (chosen with "
                    "benchmarks/validate_policy.py on training-pool episodes)")
    ap.add_argument("--ship-inference", default="rank=false,num_samples=1", help="inference defaults written into the exported config, "
                    "KEY=JSON,... (e.g. rank=false,num_samples=1), chosen on the training-pool validation")
    ap.add_argument("--print", action="store_true", help="print the commands only")
    args = ap.parse_args(argv)
    minutes = {"prior": args.prior_minutes, "online": args.online_minutes, "online2": args.online2_minutes}
    everything = [s for s in stages if s != "online-finetune"]  # that arm was stopped early: run it on its own
    for s in everything if args.stage == "all" else [args.stage]:
        run_stage(s, minutes, args.print, args.ship, args.ship_inference)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
