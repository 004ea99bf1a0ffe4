"""``navol demo``: the main job on the embedded default, end to end, in minutes on 2 CPU cores.

It runs the same ``navol`` commands a user would type, one stage after another,
and logs each command line so the run doubles as a recipe:

1. scenes    — one procedural scene per style, saved and previewed (top-down PNGs);
2. plan      — the privileged expert's path in one of them (PNG);
3. data      — ``navol data collect``: expert rollouts with per-episode randomisation;
4. offline   — ``navol train offline``: the NavDP-style prior on that data;
5. online    — ``navol train online --init PRIOR``: NavOL online imitation iterations;
6. evaluate  — ``navol bench eval`` of baselines, both policies and the shipped trained
               policy ``checkpoints/<SHIPPED>`` on the first episodes of each scene of
               the shipped held-out benchmark ``navol-procedural-v1``;
7. report    — ``navol bench report``: the paper-style table, CSV and plots.

The budgets are small so the whole job fits in ~5 minutes: the policies it trains
are far from converged and their numbers say nothing about NavOL's merit; the
shipped checkpoint (trained by ``benchmarks/recipe_cpu_small_v1.py``, results in
docs/policy_results.md) is the trained one. Everything goes under ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import shlex
import time
from dataclasses import dataclass
from pathlib import Path

from navol.config import add_config_args, check_range, config_from_args

log = logging.getLogger("navol.demo")
#: the trained checkpoint the demo evaluates beside its own tiny-budget policies (checkpoints/<this>)
SHIPPED = "cpu-small-v2"



@dataclass(frozen=True)
class DemoConfig:
    """Budgets of the demo's stages (defaults: ~3 minutes on 2 CPU cores, set-up aside)."""

    seed: int = 0  # seed of scenes, data, training and evaluation
    collect_envs: int = 8  # envs of the expert data collection
    collect_steps: int = 150  # steps of the expert data collection (samples = steps x envs)
    offline_steps: int = 150  # optimizer steps of the offline prior
    online_iterations: int = 2  # rollout + update iterations of online imitation
    online_envs: int = 8  # envs N of each online rollout
    online_steps: int = 24  # steps T of each online rollout
    eval_episodes_per_scene: int = 2  # held-out benchmark episodes per scene (8 scenes)
    eval_envs: int = 16  # parallel envs of the evaluator (in all, split between its workers)
    eval_workers: int = 2  # evaluation processes (navol bench eval --workers; 1 = one process)
    eval_max_seconds: float = 45.0  # episode time limit during evaluation [s] (0 = the benchmark's 120 s)
    baselines: tuple[str, ...] = ("oracle", "straight", "reactive")  # non-learned agents to evaluate
        # (oracle, straight, reactive, random)
    torch_threads: int = 1  # torch intra-op threads (1 is fastest on a shared 2-core CPU)

    def __post_init__(self) -> None:
        for f in ("collect_envs", "collect_steps", "offline_steps", "online_iterations", "online_envs",
                  "online_steps", "eval_episodes_per_scene", "eval_envs", "eval_workers", "torch_threads"):
            check_range(self, f, 1)
        check_range(self, "eval_max_seconds", 0.0)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: scenes -> expert -> offline + online training -> "
                                    "benchmark -> report (CPU, ~3 min)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/demo", help="output directory [default: runs/demo]")
    p.add_argument("--benchmark", default=None,
                   help="the shipped benchmark navol-procedural-v1 [default: $NAVOL_BENCHMARKS/navol-procedural-v1, "
                        "./benchmarks/navol-procedural-v1, or the source checkout's]")
    p.add_argument("--shipped-policy", default=None,
                   help="trained checkpoint evaluated beside the demo's own tiny-budget policies "
                        f"[default: checkpoints/{SHIPPED} of the repository holding the benchmark; 'none' = skip]")
    add_config_args(p, DemoConfig)
    p.set_defaults(func=run)


def _navol(argv: list[str], stage: str, timings: dict[str, float]) -> None:
    """Run one ``navol`` command in this process, logging it; a failure stops the demo."""
    from navol.cli import build_parser
    from navol.errors import NavolError

    log.info("[%s] $ navol %s", stage, " ".join(shlex.quote(a) for a in argv))
    t0 = time.perf_counter()
    args = build_parser().parse_args(argv)
    rc = int(args.func(args) or 0)
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0
    if rc != 0:
        raise NavolError(f"demo stage {stage!r} failed (exit code {rc}): navol {' '.join(argv)}")


def _latest(run_dir: Path) -> Path:
    from navol.errors import NavolError

    cks = sorted((run_dir / "checkpoints").glob("iter-*"))
    if not cks:
        raise NavolError(f"{run_dir}: the run wrote no checkpoint")
    return cks[-1]


def _scenes(cfg: DemoConfig, out: Path, t: dict[str, float]) -> None:
    for style in ("home", "office", "cluttered"):
        f = out / "scenes" / f"{style}-{cfg.seed}.npz"
        _navol(["scenes", "generate", "--style", style, "--seed", str(cfg.seed), "--out", str(f)], "scenes", t)
        _navol(["scenes", "preview", str(f), "--out", str(f.with_suffix(".png"))], "scenes", t)


def _plan(cfg: DemoConfig, out: Path, t: dict[str, float]) -> None:
    import numpy as np

    from navol.nav.sampler import EpisodeSampler, EpisodeSamplerConfig
    from navol.nav.walkable import WalkableMap, WalkableMapConfig
    from navol.scenes import Scene

    f = out / "scenes" / f"home-{cfg.seed}.npz"
    wmap = WalkableMap.build(Scene.load(f), 0, 0.25, 0.8, WalkableMapConfig())
    ep = EpisodeSampler(EpisodeSamplerConfig()).sample(wmap, np.random.default_rng(cfg.seed), 1)[0]
    _navol(["plan", str(f), "--start", f"{ep.start[0]:.3f}", f"{ep.start[1]:.3f}",
            "--goal", f"{ep.goal[0]:.3f}", f"{ep.goal[1]:.3f}", "--out", str(out / "plan.png")], "plan", t)


def _train(cfg: DemoConfig, out: Path, t: dict[str, float]) -> tuple[Path, Path]:
    thr = ["--torch-threads", str(cfg.torch_threads)]
    _navol(["data", "collect", "--out", str(out / "data"), "--num-envs", str(cfg.collect_envs),
            "--num-steps", str(cfg.collect_steps), "--seed", str(cfg.seed), "--no-progress", *thr], "data", t)
    _navol(["train", "offline", "--data", str(out / "data"), "--steps", str(cfg.offline_steps),
            "--checkpoint-every", str(cfg.offline_steps), "--seed", str(cfg.seed), "--run-root", str(out),
            "--run-name", "offline", "--no-progress", *thr], "offline", t)
    prior = _latest(out / "offline")
    _navol(["train", "online", "--init", str(prior), "--iterations", str(cfg.online_iterations),
            "--num-envs", str(cfg.online_envs), "--num-steps", str(cfg.online_steps), "--seed", str(cfg.seed),
            "--checkpoint-every", str(cfg.online_iterations), "--run-root", str(out), "--run-name", "online",
            "--no-progress", *thr], "online", t)
    return prior, _latest(out / "online")


def _evaluate(cfg: DemoConfig, out: Path, agents: dict[str, str], bench: Path, t: dict[str, float]) -> list[Path]:
    """One ``bench eval`` of every agent over the same episodes (the scenes are built once)."""
    pairs = [a for name, agent in agents.items() for a in ("--agent", agent, "--name", name)]
    _navol(["bench", "eval", *pairs, "--benchmark", str(bench),
            "--out", str(out / "eval"), "--episodes-per-scene", str(cfg.eval_episodes_per_scene),
            "--num-envs", str(cfg.eval_envs), "--workers", str(cfg.eval_workers), "--seed", str(cfg.seed),
            "--max-seconds", str(cfg.eval_max_seconds)], "evaluate", t)
    return [out / "eval" / f"{name}.csv" for name in agents]


def _shipped_policy(explicit: str | None, bench: Path) -> Path | None:
    """The shipped trained checkpoint to evaluate, or None ('none', or not found: logged)."""
    if explicit == "none":
        return None
    path = Path(explicit) if explicit else Path(bench).resolve().parents[1] / "checkpoints" / SHIPPED
    if not (path / "config.json").is_file():
        if explicit:
            from navol.errors import InputError
            raise InputError(f"--shipped-policy {explicit}: not a policy checkpoint (no config.json)")
        log.warning("no shipped checkpoint at %s: evaluating the demo's own policies only", path)
        return None
    return path


def run(args: argparse.Namespace) -> int:
    import torch

    from navol.bench.benchmark import find_shipped_benchmark

    cfg = config_from_args(DemoConfig, args)
    bench = find_shipped_benchmark(explicit=args.benchmark)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    t: dict[str, float] = {}
    start = time.perf_counter()
    _scenes(cfg, out, t)
    _plan(cfg, out, t)
    prior, online = _train(cfg, out, t)
    agents = {b: b for b in cfg.baselines}
    agents.update({"offline-prior": f"policy:{prior}", "navol-online": f"policy:{online}"})
    shipped = _shipped_policy(args.shipped_policy, bench)
    if shipped is not None:
        agents[f"shipped-{shipped.name}"] = f"policy:{shipped}"
    results = _evaluate(cfg, out, agents, bench, t)
    _navol(["bench", "report", *map(str, results), "--out", str(out / "report"), "--benchmark", str(bench)],
           "report", t)
    t["total"] = time.perf_counter() - start
    summary = {"config": dataclasses.asdict(cfg), "seconds": {k: round(v, 1) for k, v in t.items()},
               "report": str(out / "report"), "checkpoints": {"offline": str(prior), "online": str(online)}}
    (out / "demo.json").write_text(json.dumps(summary, indent=2))
    table = out / "report" / "report.md"
    if table.exists():
        print(table.read_text())
    print(f"demo finished in {t['total']:.0f} s; outputs in {out} (report: {out / 'report'})")
    print("note: the demo's own training budgets are tiny: its offline-prior / navol-online rows are a smoke "
          f"test; the trained policy is the shipped-{shipped.name if shipped else SHIPPED} row (full results: "
          "docs/policy_results.md).")
    return 0
