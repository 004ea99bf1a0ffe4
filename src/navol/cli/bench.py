"""``navol bench``: build benchmarks, evaluate agents, compare and report results.

Verbs: ``build --scenes ... --out DIR`` (fixed episodes + manifest),
``eval --agent NAME [--agent NAME ...] --benchmark DIR --out DIR`` (one record
per episode and agent; several agents run over the same episodes on one env),
``compare A B`` (paired difference in SR / SPL with bootstrap 95 % CI),
``report RESULTS... --out DIR`` (paper-style table, CSV, plots),
``import --scene S --episodes FILE --out DIR`` (existing NavOL/NavDP pairs),
``verify DIR`` (regenerate scenes and check their hashes),
``pipeline --out DIR`` (small build -> evaluate -> report run).
"""

from __future__ import annotations

import argparse
import json
import logging

from navol.cli.argtypes import int_at_least, nonneg_int, positive_int

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    """Add ``navol bench`` and its sub-verbs."""
    p = subparsers.add_parser("bench", help="benchmark: build, evaluate, compare, report",
                              description="Build benchmarks, evaluate agents, compare and report results.")
    sub = p.add_subparsers(dest="bench_verb", metavar="BENCH_VERB")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    from navol.bench.build import BenchmarkBuildConfig
    from navol.bench.evaluator import EvalConfig
    from navol.config import add_config_args

    b = sub.add_parser("build", help="sample fixed start-goal pairs (easy to hard) and write a benchmark")
    b.add_argument("--scenes", nargs="+", required=True,
                   help="scenes: STYLE:SEED[:SIZE] (procedural, e.g. home:1000003) or .npz files")
    b.add_argument("--episodes", type=positive_int, default=None, help="pairs per scene (= --episodes-per-scene)")
    b.add_argument("--out", required=True, help="benchmark directory to write")
    b.add_argument("--allow-training-seeds", action="store_true",
                   help="allow procedural seeds below the reserved benchmark range (not held out!)")
    add_config_args(b, BenchmarkBuildConfig)
    b.set_defaults(func=cmd_build)

    e = sub.add_parser("eval", help="evaluate agents on a benchmark (records per episode)")
    e.add_argument("--agent", required=True, action="append",
                   help="oracle | straight | reactive | random | policy:CHECKPOINT_DIR"
                        "[@num_samples=S,sampler=ddpm|ddim,steps=T,rank=true|false,...]; repeat for several agents")
    e.add_argument("--benchmark", required=True, help="benchmark directory")
    e.add_argument("--out", required=True, help="output directory (AGENT.csv and AGENT.json per agent)")
    e.add_argument("--name", default=None, action="append",
                   help="agent label in records and reports (one per --agent, in order)")
    e.add_argument("--scene-source", choices=("spec", "file"), default="spec",
                   help="regenerate procedural scenes from their specs (default) or read shipped files")
    e.add_argument("--workers", type=positive_int, default=1,
                   help="evaluation processes; the episodes and --num-envs are split between them, each gets "
                        "cores/W torch and renderer threads [default: 1]")
    add_config_args(e, EvalConfig)
    e.set_defaults(func=cmd_eval)

    i = sub.add_parser("import", help="a benchmark from an existing NavOL (N,7) / NavDP (N,5) episode file")
    i.add_argument("--scene", required=True, help="the episodes' scene: a .npz file or STYLE:SEED[:SIZE]")
    i.add_argument("--episodes", required=True, help="sample_<N>.npy (NavOL) or *_start_goal_pairs.npy (NavDP)")
    i.add_argument("--layout", choices=("navol", "navdp"), default=None, help="force the layout (default: detect)")
    i.add_argument("--out", required=True, help="benchmark directory to write")
    add_config_args(i, BenchmarkBuildConfig)
    i.set_defaults(func=cmd_import)

    v = sub.add_parser("verify", help="check every scene and episode file of a benchmark against its manifest")
    v.add_argument("benchmark", help="benchmark directory")
    v.add_argument("--scene-source", choices=("spec", "file"), default="spec", help="as for eval")
    v.set_defaults(func=cmd_verify)

    pl = sub.add_parser("pipeline", help="small end to end run: (build) -> evaluate baselines [+ policy] -> report")
    pl.add_argument("--out", required=True, help="output directory (benchmark/, results/, report/)")
    pl.add_argument("--benchmark", default=None,
                    help="evaluate this benchmark (default: build a small one from --scenes into OUT/benchmark)")
    pl.add_argument("--scenes", nargs="+", default=["home:1000101", "office:1000102", "cluttered:1000103"],
                    help="scenes of the small benchmark [default: one per style, reserved seeds]")
    pl.add_argument("--episodes", type=positive_int, default=8, help="episodes per scene [default: 8]")
    pl.add_argument("--agents", default="oracle,straight,reactive,random",
                    help="comma-separated agents (policy:DIR allowed) [default: oracle,straight,reactive,random]")
    pl.add_argument("--num-envs", type=positive_int, default=16, help="parallel envs [default: 16]")
    pl.add_argument("--size", type=int_at_least(8), default=64, help="image width = height [px] [default: 64]")
    pl.add_argument("--seed", type=nonneg_int, default=0, help="eval / bootstrap seed [default: 0]")
    pl.add_argument("--scene-source", choices=("spec", "file"), default="spec", help="as for eval")
    pl.set_defaults(func=cmd_pipeline)

    c = sub.add_parser("compare", help="paired difference of two agents on the same episodes")
    c.add_argument("a", help="results file of agent A (.csv or .json)")
    c.add_argument("b", help="results file of agent B (.csv or .json)")
    c.add_argument("--seed", type=nonneg_int, default=0, help="bootstrap seed [default: 0]")
    c.add_argument("--resamples", type=int_at_least(100), default=2000, help="bootstrap resamples [default: 2000]")
    c.add_argument("--json", dest="json_out", default=None, help="also write the comparison as JSON here")
    c.set_defaults(func=cmd_compare)

    r = sub.add_parser("report", help="paper-style Markdown table, CSV and plots for several agents")
    r.add_argument("results", nargs="+", help="results files (.csv or .json), one per agent")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--benchmark", default=None,
                   help="benchmark directory: draws scene walls under failure traces")
    r.add_argument("--seed", type=nonneg_int, default=0, help="bootstrap / failure-sample seed [default: 0]")
    r.add_argument("--failures", type=nonneg_int, default=6, help="failure traces per agent [default: 6]")
    r.set_defaults(func=cmd_report)


def cmd_build(args: argparse.Namespace) -> int:
    """Build a benchmark directory and print its summary."""
    import dataclasses

    from navol.bench.build import BenchmarkBuildConfig, build_benchmark, parse_scene_arg
    from navol.seeds import RESERVED_SEED_MIN
    from navol.config import config_from_args
    from navol.errors import InputError

    cfg = config_from_args(BenchmarkBuildConfig, args)
    if args.episodes is not None:
        cfg = dataclasses.replace(cfg, episodes_per_scene=args.episodes)
    sources = [parse_scene_arg(s) for s in args.scenes]
    low = [s.name for s in sources if s.spec and s.spec["spec"]["seed"] < RESERVED_SEED_MIN]
    if low and not args.allow_training_seeds:
        raise InputError(f"scenes {low} use seeds below {RESERVED_SEED_MIN:,}, which training may use: a "
                         "benchmark on them is not held out (pass --allow-training-seeds to build anyway)")
    m = build_benchmark(sources, args.out, cfg)
    diffs = {d: sum(e.difficulty == d for e in m.episodes) for d in ("easy", "medium", "hard")}
    print(f"benchmark {m.name!r} v{m.version}: {len(m.scenes)} scenes, {len(m.episodes)} episodes {diffs} "
          f"-> {args.out}")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """Import an episode file into a one-scene benchmark."""
    from navol.bench.build import BenchmarkBuildConfig, import_benchmark, parse_scene_arg
    from navol.config import config_from_args

    cfg = config_from_args(BenchmarkBuildConfig, args)
    m = import_benchmark(parse_scene_arg(args.scene), args.episodes, args.out, cfg, args.layout)
    diffs = {d: sum(e.difficulty == d for e in m.episodes) for d in ("easy", "medium", "hard")}
    print(f"imported {len(m.episodes)} episodes {diffs} of {args.episodes} -> {args.out}")
    return 0


def _load_benchmark(path: str, source: str):
    from navol.bench.benchmark import Benchmark

    return Benchmark(path, scene_source=source)


def cmd_eval(args: argparse.Namespace) -> int:
    """Evaluate agents over the same episodes; write AGENT.csv / AGENT.json each; print SR / SPL
    and throughput per agent."""
    from pathlib import Path

    from navol.bench.evaluator import EvalConfig, Evaluator
    from navol.bench.records import write_records
    from navol.bench.registry import make_agent
    from navol.config import config_from_args
    from navol.errors import InputError

    cfg = config_from_args(EvalConfig, args)
    specs = list(args.agent)
    names = list(args.name or [None] * len(specs))
    if len(names) != len(specs):
        raise InputError(f"bench eval: {len(names)} --name for {len(specs)} --agent (give one per agent or none)")
    out = Path(args.out)
    bench = _load_benchmark(args.benchmark, args.scene_source)
    if args.workers > 1:
        from navol.bench.workers import evaluate_in_workers

        results = evaluate_in_workers(args.benchmark, specs, names, cfg, args.workers, args.scene_source,
                                      progress=not args.quiet)
    else:
        agents = [make_agent(s, bench.manifest, cfg.seed) for s in specs]
        with Evaluator(bench, cfg) as ev:
            results = ev.run_many(agents, names, progress=not args.quiet)
    stems = [_stem(r.agent) for r in results]
    if len(set(stems)) != len(stems):
        raise InputError(f"bench eval: agent labels {[r.agent for r in results]} give clashing file names {stems}")
    for res, stem in zip(results, stems):
        paths = [write_records(out / f"{stem}.csv", res), write_records(out / f"{stem}.json", res)]
        print(f"{res.agent} on {bench.name}: {_summary_line(res)}")
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_pipeline(args: argparse.Namespace) -> int:
    """Build (or take) a benchmark, evaluate agents, write the report; print where everything is."""
    from pathlib import Path

    from navol.bench.build import BenchmarkBuildConfig, build_benchmark, parse_scene_arg
    from navol.bench.evaluator import EvalConfig, Evaluator
    from navol.bench.records import write_records
    from navol.bench.registry import make_agent
    from navol.bench.report import write_report

    out = Path(args.out)
    bench_dir = args.benchmark
    if bench_dir is None:
        bench_dir = out / "benchmark"
        cfg = BenchmarkBuildConfig(name="navol-pipeline", episodes_per_scene=args.episodes, seed=args.seed,
                                   camera_width=args.size, camera_height_px=args.size)
        build_benchmark([parse_scene_arg(s) for s in args.scenes], bench_dir, cfg)
    bench = _load_benchmark(str(bench_dir), args.scene_source)
    results = []
    with Evaluator(bench, EvalConfig(num_envs=args.num_envs, seed=args.seed, width=args.size, height=args.size,
                                     episodes_per_scene=args.episodes if args.benchmark else 0)) as ev:
        for spec in args.agents.split(","):
            res = ev.run(make_agent(spec.strip(), bench.manifest, args.seed), progress=not args.quiet)
            write_records(out / "results" / f"{_stem(res.agent)}.json", res)
            write_records(out / "results" / f"{_stem(res.agent)}.csv", res)
            results.append(res)
            print(f"{res.agent}: {_summary_line(res)}")
    paths = write_report(results, out / "report", seed=args.seed, scene_lookup=bench.scene)
    print(f"report: {paths['markdown']}")
    return 0


def _stem(label: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "agent"


def _summary_line(res) -> str:
    from navol.bench.metrics import OVERALL

    o = res.summary()[OVERALL]
    return (f"{len(res.records)} episodes, mSR {100 * o['success'].mean:.1f} % [{100 * o['success'].lo:.1f}, "
            f"{100 * o['success'].hi:.1f}], mSPL {100 * o['spl'].mean:.1f} % [{100 * o['spl'].lo:.1f}, "
            f"{100 * o['spl'].hi:.1f}], Euclidean mSPL {100 * o['spl_euclidean'].mean:.1f} %; "
            f"{res.meta['episodes_per_minute']:.1f} episodes/min, {res.meta['env_steps_per_second']:.0f} "
            f"env-steps/s at N = {res.meta['num_envs']}{_workers(res.meta)}{_split(res.meta)}")


def _workers(meta: dict) -> str:
    w = int(meta.get("workers", 1))
    return f" in {w} workers" if w > 1 else ""


def _split(meta: dict) -> str:
    """' (agent A s, env E s; samples=...)' where the result has those facts."""
    parts = []
    if "agent_seconds" in meta:
        parts.append(f"agent {meta['agent_seconds']:.1f} s, env {meta['env_seconds']:.1f} s")
    if meta.get("agent_settings"):
        parts.append(", ".join(f"{k}={v}" for k, v in meta["agent_settings"].items()))
    return f" ({'; '.join(parts)})" if parts else ""


def cmd_verify(args: argparse.Namespace) -> int:
    """Check every scene hash and every scene's episode hash of a benchmark."""
    bench = _load_benchmark(args.benchmark, args.scene_source)
    counts = bench.verify_all()
    sources = " and ".join(t for t in (f"{counts['regenerated']} regenerated from their specs" if counts["regenerated"] else "",
                                       f"{counts['files']} scene files" if counts["files"] else "") if t)
    print(f"benchmark {bench.name!r}: {len(bench.scene_names)} scenes ({sources}) and {len(bench)} episodes "
          "verified against the manifest hashes")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Print the paired comparison B − A, the sign spelled with the agents' names."""
    from navol.bench.comparison import compare_results
    from navol.bench.records import read_records

    cmp = compare_results(read_records(args.a), read_records(args.b), args.resamples, args.seed)
    print(cmp.to_text())
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump(cmp.to_dict(), fh, indent=1)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report directory and print where its files are."""
    from navol.bench.records import read_records
    from navol.bench.report import write_report

    results = [read_records(p) for p in args.results]
    lookup = None
    if args.benchmark:
        from navol.bench.benchmark import Benchmark

        lookup = Benchmark(args.benchmark).scene
    paths = write_report(results, args.out, seed=args.seed, num_failures=args.failures, scene_lookup=lookup)
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0
