"""The cpu-small-v2 recipe: its levers measured on validation, the best continued online, v2 against v1.

    python benchmarks/recipe_cpu_small_v2.py --print                 # every command, nothing run
    python benchmarks/recipe_cpu_small_v2.py --stage all --jobs 2    # everything still to do
    python benchmarks/recipe_cpu_small_v2.py --stage prior/recovery  # one stage (and what it needs)
    python benchmarks/recipe_cpu_small_v2.py --stage report          # docs/recipe_v2.md

What the stages are: ``navol.experiment.levers`` (levers ``base``, ``recovery``, ``rays``,
``recovery-rays``; validation on ``benchmarks/navol-val-v1``) and ``navol.experiment.sampling_levers``
(round 3: the same checkpoints with other inference). They run on the same resumable
runner as ``navol reproduce``: a finished stage is skipped, a killed one continues, every command's
CPU time is charged, and the artifacts (records, metrics, commands, the checkpoints a fresh clone
needs) go to ``results/cpu-small-v2/`` for committing. The online stage and the benchmark
runs appear once every prior is evaluated (the choice is made from their records), v2's benchmark
evaluation once every online run is evaluated on validation (v2 is the best of the prior and the online
runs there).
Exporting the result to ``checkpoints/cpu-small-v2`` is ``--stage export``, once v2 − v1 is measured.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
from pathlib import Path

from navol.bench.records import ResultSet
from navol.bench.registry import inference_overrides
from navol.config import apply_overrides
from navol.errors import ConfigError
from navol.experiment.cooldown_levers import (COOLDOWNS, build_cooldown_stages, cooldown_path, cooldown_rows,
                                              cooldown_runs)
from navol.experiment.lever_report import lever_report
from navol.experiment.levers import (LEVERS, ONLINE, ROUND2, SEEDS, LeverStudyConfig, benchmark_records,
                                     build_lever_stages, chosen_lever, chosen_v2, prior_path, round2_candidate)
from navol.experiment.online_levers import ONLINE_PRIORS, build_online_stages, online_path, online_rows
from navol.experiment.orchestra import with_needs
from navol.experiment.plan import EVAL_INFERENCE
from navol.experiment.report import eval_records
from navol.experiment.statistics import paired_estimate, words
from navol.experiment.runner import StageRunner
from navol.experiment.sampling_levers import SAMPLED, build_sampling_stages, sampling_rows
from navol.experiment.snapshots import (NOISE_PRIORS, NOISE_SEEDS, SNAPSHOT, SNAPSHOT_LEVERS, build_snapshot_stages,
                                       snapshot_priors, snapshot_rows)
from navol.serve.calibration import CalibrationConfig

#: the order in which ``all`` works through the stages (training first, the benchmark last)
ORDER = ("heldout", "data/base", "data/recovery", *(f"prior/{lv}" for lv in LEVERS),
         *(f"eval:prior/{lv}" for lv in LEVERS), *ONLINE, *(f"eval:{name}" for name in ONLINE), "eval:benchmark/v2",
         "eval:benchmark/v1", *(f"data/{d}" for d, _ in ROUND2.values()), *(f"prior/{lv}" for lv in ROUND2),
         *(f"eval:prior/{lv}" for lv in ROUND2), *(f"prior/{lv}" for lv in SEEDS),
         *(f"eval:prior/{lv}" for lv in SEEDS),
         *(f"eval:sampling/{v}/{ck.replace('/', '-')}" for ck, vs in SAMPLED.items() for v in vs),
         *(f"eval:benchmark/v2-{lv}" for lv in ROUND2),
         *(f"eval:prior/{p}/snapshot-{SNAPSHOT}" for lv in SNAPSHOT_LEVERS
           for p in snapshot_priors(LeverStudyConfig(), lv).values()),
         *(f"eval:prior/{p}/noise-{k}" for p in NOISE_PRIORS for k in NOISE_SEEDS),
         *ONLINE_PRIORS, *(f"eval:{n}{s}" for n in ONLINE_PRIORS for s in ("", f"/snapshot-{SNAPSHOT}")),
         *(f"eval:benchmark/{n}" for n in ONLINE_PRIORS),
         *(n for a in COOLDOWNS for n, _ in cooldown_runs(LeverStudyConfig(), a).values()),
         *(f"eval:{n}{s}" for a in COOLDOWNS for n, _ in cooldown_runs(LeverStudyConfig(), a).values()
           for s in ("", f"/snapshot-{SNAPSHOT}")),
         *(f"eval:benchmark/{a}" for a in COOLDOWNS))


def _resolve(request: str, stages: dict) -> list[str]:
    if request == "all":
        return [n for n in ORDER if n in stages]
    names = []
    for part in request.split(","):
        part = part.strip()
        match = [part] if part in stages else [n for n in stages if n.split("/")[0] == part]
        if not match:
            raise SystemExit(f"--stage: unknown stage {part!r}; stages: {', '.join(stages)}, all, report, export")
        names += [n for n in match if n not in names]
    return with_needs(names, stages)


def _candidate_benchmark(lever: str) -> str:
    """Where a later round's candidate ``lever`` (a round-2 lever's prior, a round-4 online run or a round-5 arm)
    is evaluated on the benchmark (its stage is ``eval:`` this)."""
    return f"benchmark/{lever}" if lever in COOLDOWNS or lever in ONLINE_PRIORS else f"benchmark/v2-{lever}"


def _candidate_records(cfg: LeverStudyConfig, lever: str) -> ResultSet | None:
    """The benchmark records of a later round's candidate ``lever``."""
    return eval_records(Path(cfg.results), _candidate_benchmark(lever), f"cpu-small-v2-{lever}")


def _export_source(cfg: LeverStudyConfig, candidate: str | None):
    """(stage, lever, its benchmark records, the stages of its training path) of what ``--stage export``
    exports: round 1's v2, or ``candidate``, a later round's candidate (a round-2 lever's prior
    ``prior/<candidate>``, a round-4 online run ``<candidate>``, or a round-5 arm's seed-0 run
    ``cooldown/<candidate>``)."""
    if candidate is None:
        stage, lever = chosen_v2(cfg), chosen_lever(cfg)
        return stage, lever, benchmark_records(cfg)[1], (prior_path(lever) if lever else []) + (
            [stage] if stage in ONLINE else [])
    if candidate in COOLDOWNS:
        return f"cooldown/{candidate}", candidate, _candidate_records(cfg, candidate), cooldown_path(candidate)
    if candidate in ONLINE_PRIORS:
        return candidate, candidate, _candidate_records(cfg, candidate), online_path(candidate)
    if candidate not in ROUND2:
        raise SystemExit(f"export: --candidate must be a round-2 lever ({', '.join(ROUND2)}), a round-4 online run "
                         f"({', '.join(ONLINE_PRIORS)}) or a round-5 arm ({', '.join(COOLDOWNS)}), got {candidate!r}")
    return f"prior/{candidate}", candidate, _candidate_records(cfg, candidate), prior_path(candidate)


def _against_shipped(cfg: LeverStudyConfig, out: Path, lever: str, new: ResultSet) -> str | None:
    """The benchmark difference of the policy to export (``lever``'s, records ``new``) to the one shipped at
    ``out`` (its ``training.json``'s lever), where that is another lever's; SystemExit if the new one is worse
    with a paired CI below 0, or if the shipped one's benchmark records are missing."""
    meta = out / "training.json"
    if not meta.is_file():
        return None
    shipped = json.loads(meta.read_text()).get("lever")
    if shipped in (None, lever):
        return None
    later = shipped in ROUND2 or shipped in ONLINE_PRIORS or shipped in COOLDOWNS
    old = _candidate_records(cfg, shipped) if later else benchmark_records(cfg)[1]
    if old is None:
        which = _candidate_benchmark(shipped) if later else "benchmark/v2"
        raise SystemExit(f"export: the shipped policy's ({shipped}) benchmark records are missing; evaluate it "
                         f"(--stage eval:{which}) before replacing it")
    diff = paired_estimate([old], [new])
    text = words(lever, f"shipped {shipped}", diff)
    if diff.episodes[1] < 0:
        raise SystemExit(f"export: refused, the new policy is worse than the shipped one ({text})")
    return text


def _export(cfg: LeverStudyConfig, out: Path, candidate: str | None = None,
            cal: CalibrationConfig = CalibrationConfig()) -> None:
    """Copy v2's checkpoint (round 1's, or ``candidate``'s prior) to ``out`` with the evaluation's inference as
    its defaults (one sample, no ranking: what the benchmark measured), its NavDP stop-value offset measured
    (``navol policy calibrate --write``'s, with ``cal``) and ``training.json``; refused unless it beats v1 on the
    benchmark with a paired 95 % CI above 0. Built beside ``out`` and swapped in at the end: a failed export
    leaves the shipped checkpoint as it was."""
    res = Path(cfg.results)
    v1 = benchmark_records(cfg)[0]
    stage, lever, v2, path = _export_source(cfg, candidate)
    if v1 is None or v2 is None:
        which = _candidate_benchmark(candidate) if candidate else "benchmark/v2"
        raise SystemExit(f"export: evaluate v1 and v2 on the benchmark first (--stage eval:{which})")
    diff = paired_estimate([v1], [v2])
    if diff.episodes[0] <= 0:
        raise SystemExit(f"export: refused, v2 does not beat v1 ({words('v2', 'v1', diff)})")
    against = _against_shipped(cfg, out, lever, v2)
    tmp = out.with_name(f".{out.name}.export")
    if tmp.exists():
        shutil.rmtree(tmp)
    shutil.copytree(res / stage / "checkpoint", tmp)
    try:
        _calibrated_copy(tmp, out, cal)
        facts = {name: json.loads((res / name / "DONE").read_text()) for name in path}
        (tmp / "training.json").write_text(json.dumps({
            "recipe": "benchmarks/recipe_cpu_small_v2.py", "command": "python benchmarks/recipe_cpu_small_v2.py "
            f"--stage {','.join(path)} --jobs 2", "lever": lever, "checkpoint_of": stage, "inference": EVAL_INFERENCE,
            "core_hours": round(sum(f["core_minutes"] for f in facts.values()) / 60, 2),
            "benchmark": words("v2", "v1", diff), **({"against_shipped": against} if against else {}),
            "stages": facts}, indent=2) + "\n")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    print(f"exported {res / stage / 'checkpoint'} -> {out} (inference {EVAL_INFERENCE})")


def _calibrated_copy(ckpt: Path, final: Path, cal: CalibrationConfig) -> None:
    """Give the checkpoint copy ``ckpt`` (to become ``final``) the evaluation's inference and the NavDP
    stop-value offset measured with that inference."""
    from navol.policy.checkpoint import load_checkpoint  # torch: only the export needs it
    from navol.serve.calibration import closed_loop_values, describe, navdp_offset, write_offset

    policy, _ = load_checkpoint(ckpt)  # strict
    meta = json.loads((ckpt / "config.json").read_text())
    meta["config"]["inference"] = dataclasses.asdict(inference_overrides(policy.cfg.inference, EVAL_INFERENCE))
    (ckpt / "config.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    policy, _ = load_checkpoint(ckpt)
    values = closed_loop_values(policy, cal)  # with the inference just written
    offset = navdp_offset(values, cal)
    write_offset(ckpt, offset, cal, values.size, command=f"navol policy calibrate {final} --write")
    print(describe(values, offset, cal, float(policy.cfg.inference.navdp_value_offset)))


def _calibration(spec: str) -> CalibrationConfig:
    """``--calibration``'s ``field=value,...`` over CalibrationConfig's defaults; SystemExit names a bad one."""
    items = [x.strip() for x in spec.split(",") if x.strip()]
    bad = [x for x in items if "=" not in x]
    if bad:
        raise SystemExit(f"--calibration: expected field=value, got {bad[0]!r}")
    try:
        return apply_overrides(CalibrationConfig(), dict(x.split("=", 1) for x in items))
    except ConfigError as e:
        raise SystemExit(f"--calibration: {e}") from None


def _stages(cfg: LeverStudyConfig, jobs: int) -> dict:
    """Every stage known now: the levers' (later ones once the choices before them are made) and round 3's."""
    return {**build_lever_stages(cfg, chosen_lever(cfg), jobs, chosen_v2(cfg), round2_candidate(cfg)),
            **build_sampling_stages(cfg, jobs), **build_snapshot_stages(cfg, jobs),
            **build_online_stages(cfg, jobs), **build_cooldown_stages(cfg, jobs)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stage", default="all", help="all | report | export | a stage or stages, comma-separated")
    ap.add_argument("--jobs", type=int, default=1, help="stages side by side, one core each [1]")
    ap.add_argument("--print", action="store_true", help="show the commands, run nothing")
    ap.add_argument("--prior-steps", type=int, default=LeverStudyConfig.prior_steps,
                    help=f"offline pretraining per lever, optimiser steps [{LeverStudyConfig.prior_steps}]")
    ap.add_argument("--online-iterations", type=int, default=LeverStudyConfig.online_iterations,
                    help=f"online imitation from the chosen prior, iterations [{LeverStudyConfig.online_iterations}]")
    ap.add_argument("--results", default=LeverStudyConfig.results)
    ap.add_argument("--work", default=LeverStudyConfig.work)
    ap.add_argument("--docs", default="docs/recipe_v2.md")
    ap.add_argument("--export-to", default="checkpoints/cpu-small-v2")
    ap.add_argument("--candidate", default=None,
                    help="--stage export: a later round's candidate (a round-2 lever, a round-4 online run or a round-5 arm) instead of round 1's v2")
    ap.add_argument("--calibration", default="", help="--stage export: fields of the NavDP stop-value calibration "
                    "(navol policy calibrate's), e.g. envs=2,steps=3 [its defaults]")
    args = ap.parse_args(argv)
    cfg = LeverStudyConfig(results=args.results, work=args.work, prior_steps=args.prior_steps,
                           online_iterations=args.online_iterations)
    stages = _stages(cfg, args.jobs)
    if args.stage == "report":
        meta = Path(args.export_to) / "training.json"
        shipped = json.loads(meta.read_text()).get("lever") if meta.is_file() else None
        docs = Path(args.docs)
        Path(args.docs).write_text(lever_report(cfg, stages, tuple(sampling_rows(cfg) + snapshot_rows(cfg) + online_rows(cfg)
                                                      + cooldown_rows(cfg)),
                                                shipped, docs.with_name(docs.stem + "_cost.png")))
        print(f"report written to {args.docs}")
        return 0
    if args.stage == "export":
        _export(cfg, Path(args.export_to), args.candidate, _calibration(args.calibration))
        return 0
    runner = StageRunner(stages, cfg.results, cfg.work, dry=args.print, echo=lambda s: print(s, flush=True))
    names = _resolve(args.stage, stages)
    runner.run(names, args.jobs)
    while args.stage == "all" and not args.print:  # later stages exist once the choices before them are made
        more = _stages(cfg, args.jobs)
        if more.keys() == stages.keys():
            break
        stages = more
        runner = StageRunner(stages, cfg.results, cfg.work, echo=lambda s: print(s, flush=True))
        runner.run(_resolve("all", stages), args.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
