"""The cpu-small-v2 recipe's report (``docs/recipe_v2.md``): its tables, from committed records only.

Round 1's levers against ``base``, the choice and the online runs from it, round 2's variants against
``recovery``, the training-seed spread, cpu-small-v1 on the validation episodes, the benchmark comparison
of a candidate with v1, the training cost, and the commands; the stages are
:mod:`navol.experiment.levers`'.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from navol.bench import metrics
from navol.bench.failures import FAILURE_CAUSES, count_failures
from navol.bench.records import ResultSet
from navol.experiment.levers import (CURVE, LEVERS, ONLINE, ROUND2, SEEDS, LeverStudyConfig, _online_records,
                                     _prior_records, _records_by_seed, _validation_records, benchmark_records,
                                     chosen_lever, chosen_v2, prior_path, round2_candidate)
from navol.experiment.plan import EVAL_INFERENCE, Stage, stage_dir
from navol.experiment.report import eval_records
from navol.experiment.statistics import arm_estimate, paired_estimate, words

__all__ = ["lever_report"]


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _failures(r: ResultSet) -> str:
    """Failure counts by cause (navol.bench.failures), in the order of the table's header."""
    return " / ".join(str(n) for n in count_failures(x.failure for x in r.records).values())


def _ade_near(res: Path, stage: str) -> str:
    """The stage's last held-out ``diag/ade_near`` [m] (its committed metrics), '–' without one."""
    path = stage_dir(res, stage) / "metrics.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.is_file() else []
    vals = [r["diag/ade_near"] for r in rows if "diag/ade_near" in r]
    return f"{vals[-1]:.3f}" if vals else "–"


def _done(res: Path, stage: str) -> dict:
    path = stage_dir(res, stage) / "DONE"
    return json.loads(path.read_text()) if path.is_file() else {}


def _path_minutes(res: Path, stages: list[str]) -> float | None:
    """The CPU-core-minutes charged to ``stages`` together, None unless every one is done."""
    minutes = [_done(res, n).get("core_minutes") for n in stages]
    return None if any(m is None for m in minutes) else float(sum(minutes))


def _minutes(res: Path, stage: str) -> str:
    return str(_done(res, stage).get("core_minutes", "–"))


def _coll(r: ResultSet) -> str:
    return f"{np.mean([x.collisions for x in r.records]):.2f}"


def _ci(r: ResultSet) -> str:
    est = arm_estimate([r])
    return f"{_pct(est.mean)} [{_pct(est.episodes[0])}, {_pct(est.episodes[1])}]"


def _per_checkpoint(sets) -> str:
    """SR, collisions per episode and failures by cause of (final, snapshot) records, three table cells, each
    written final / one before."""
    return (" / ".join(_pct(arm_estimate([r]).mean) for r in sets) + " | " + " / ".join(_coll(r) for r in sets)
            + " | " + " ; ".join(_failures(r) for r in sets))


def _collision_words(name_b: str, name_a: str, est) -> str:
    """A paired difference in colliding steps per episode (``paired_estimate(..., column="collisions")``), its
    sign in words."""
    lo, hi = est.episodes
    side = "fewer" if hi < 0 else "more" if lo > 0 else "the CI includes 0"
    return (f"{name_b} − {name_a} = {est.mean:+.2f} [{lo:+.2f}, {hi:+.2f}] (scene-weighted means, paired episode "
            f"by episode; {side})")


def _lever_rows(cfg: LeverStudyConfig, recs: dict[str, ResultSet]) -> list[str]:
    res, base = Path(cfg.results), recs.get("base")
    lines = [f"## Levers (offline priors from scratch, {cfg.prior_steps} optimiser steps each)", "",
             "| lever | data | clearance-ray loss | validation SR [95 % CI] | lever − base (paired, SR points) |"
             f" failures ({' / '.join(FAILURE_CAUSES)}) | collisions / episode | ade_near [m] | core-minutes |",
             "|---|---|---|---|---|---|---|---|---|"]
    for lever, (data, aux) in LEVERS.items():
        r, head = recs.get(lever), f"| {lever} | {data} | {'yes' if aux else 'no'} |"
        if r is None:
            lines.append(f"{head} not evaluated yet | – | – | – | – | – |")
            continue
        diff = words(lever, "base", paired_estimate([base], [r])) if base is not None and lever != "base" else (
            "reference" if lever == "base" else "–")
        lines.append(f"{head} {_ci(r)} | {diff} | {_failures(r)} | {_coll(r)} | {_ade_near(res, f'prior/{lever}')} | "
                     f"{_minutes(res, f'prior/{lever}')} |")
    return lines


def _round2_rows(cfg: LeverStudyConfig, ref: ResultSet | None) -> list[str]:
    """Round 2: each variant of ``recovery`` against it on validation, paired."""
    res = Path(cfg.results)
    lines = ["", "## Round 2: variants of the chosen lever, against it", "",
             "`recovery-fixed`: recovery's data collected in the benchmark's robot and camera; `recovery-2x`, "
             "`recovery-4x`, `recovery-8x`, `recovery-16x`: twice, four, eight and sixteen times the data and the "
             "updates (scale; recovery-16x's depth images stored in half precision, which changes a plan's first "
             "metre by a median of under 0.1 mm, `benchmarks/dataset_memory.py`); "
             "`recovery-4x-data`: recovery-4x's data with recovery's updates; `recovery-4x-steps`: recovery's data "
             "with recovery-4x's updates (scale taken apart); "
             "`recovery-contact50`: half the episodes start in contact (recovery: a quarter); `recovery-dart90`: "
             "DART heading noise up to 90° (recovery: 45°); `recovery-mem4`: recovery's data, the policy sees 4 RGB frames 1.05 s apart (7 "
             "control steps; recovery: the current frame only); `recovery-patch8`: recovery's data, RGB and depth "
             "tokens of 8 px (8 × 8 per image; recovery: 16 px, 4 × 4); `recovery-ctg`: recovery's samples with "
             f"the expert's cost-to-go probes ({cfg.ctg_bearings} directions all round, the gain on the goal of a "
             "1 m straight move, blocked = losing it), which the policy also predicts from its visual and goal "
             "tokens (an auxiliary loss); `recovery-ema`: recovery's data and updates, the prior saved as the "
             "exponential moving average of its weights (decay 1 − (1 + step)^−0.75, diffusion_policy's; "
             "recovery: the last step's weights); `recovery-cosine`: recovery's data and updates, the learning rate "
             "annealed from 5e-4 to 0 on a half cosine (diffusion_policy's schedule, no warm-up; recovery: constant); "
             "`recovery-lr1e-3`: recovery's data and updates at twice the learning rate (1e-3; recovery: 5e-4); "
             "`recovery-4x-scenes160`: recovery-4x's amount of data and updates, collected over 160 training "
             "scenes (every other dataset: 40); `recovery-4x-mem4`: recovery-4x's data and updates, recovery-mem4's "
             "frame memory; `recovery-4x-near4`: recovery-4x's data and updates, samples whose image has an "
             "obstacle within 0.5 m ahead (median depth of its central half) drawn four times as often; "
             "`recovery-4x-critic4`: recovery-4x's data and updates, the critic trained on every 4th update only, "
             "its loss weighted 4 times (the others skip its forward and backward passes).",
             "",
             "| lever | dataset | updates | validation SR [95 % CI] | lever − recovery (paired, SR points) | "
             f"failures ({' / '.join(FAILURE_CAUSES)}) | collisions / episode | ade_near [m] | "
             "core-minutes (data + prior) |", "|---|---|---|---|---|---|---|---|---|"]
    for lever, (data, scale) in ROUND2.items():
        r = _validation_records(cfg, {lever: f"prior/{lever}"}).get(lever)
        head = f"| {lever} | {data} | {cfg.prior_steps * scale} |"
        if r is None:
            lines.append(f"{head} not evaluated yet | – | – | – | – | – |")
            continue
        diff = words(lever, "recovery", paired_estimate([ref], [r])) if ref is not None else "–"
        cost = [_done(res, n).get("core_minutes") for n in (f"data/{data}", f"prior/{lever}")]
        lines.append(f"{head} {_ci(r)} | {diff} | {_failures(r)} | {_coll(r)} | {_ade_near(res, f'prior/{lever}')} "
                     f"| {' + '.join(str(c) for c in cost if c is not None) or '–'} |")
    return lines


def _seed_rows(cfg: LeverStudyConfig) -> list[str]:
    """Training-seed spread: each lever's prior at another training seed against its seed-0 prior, and the
    recovery − base and round-2 lever − recovery differences over the seeds both have evaluated (two or more)."""
    by_seed = _records_by_seed(cfg, [*LEVERS, *ROUND2])
    if not any(seed != cfg.seed for seeds in by_seed.values() for seed in seeds):
        return []
    lines = ["", "## Training-seed spread (the same data, another training seed)", "",
             "| prior | validation SR [95 % CI] | this seed − seed 0 (paired, SR points) | collisions / episode |",
             "|---|---|---|---|"]
    for name, (lever, seed) in SEEDS.items():
        r, r0 = by_seed[lever].get(seed), by_seed[lever].get(cfg.seed)
        if r is None or r0 is None:
            lines.append(f"| {lever}, seed {seed} | not evaluated yet | – | – |")
            continue
        diff = words(f"{lever} seed {seed}", "seed 0", paired_estimate([r0], [r]))
        lines.append(f"| {lever}, seed {seed} | {_ci(r)} | {diff} | {_coll(r)} |")
    for lever, ref in [("recovery", "base")] + [(lv, "recovery") for lv in ROUND2]:
        common = sorted(set(by_seed.get(lever, {})) & set(by_seed.get(ref, {})))
        if len(common) >= 2:
            est = paired_estimate([by_seed[ref][s] for s in common], [by_seed[lever][s] for s in common])
            head = "both seeds" if len(common) == 2 else f"seeds {', '.join(map(str, common))}"
            lines += ["", f"- over {head}: " + words(lever, ref, est)]
    for lever in ("base", "recovery"):
        seeds = by_seed.get(lever, {})
        if len(seeds) > 2:
            srs = ", ".join(f"{_pct(arm_estimate([seeds[s]]).mean)} (seed {s})" for s in sorted(seeds))
            lines += ["", f"- {lever}'s validation SR by training seed: {srs}; over the "
                          f"{len(seeds)}: {_pct(arm_estimate(list(seeds.values())).mean)} %"]
    return lines


def _v1_validation_rows(cfg: LeverStudyConfig, recovery: ResultSet | None) -> list[str]:
    """cpu-small-v1 (the shipped policy, online phases included) on the validation episodes, against recovery."""
    v1 = eval_records(Path(cfg.results), "validation/v1", "cpu-small-v1")
    if v1 is None:
        return []
    lines = ["", "## cpu-small-v1 on the validation episodes (a reference)", "",
             f"- cpu-small-v1: {_ci(v1)} % SR, {_coll(v1)} colliding steps per episode, failures "
             f"({' / '.join(FAILURE_CAUSES)}) {_failures(v1)}"]
    if recovery is not None:
        lines.append("- " + words("recovery (seed 0)", "cpu-small-v1", paired_estimate([v1], [recovery])))
    return lines


def _online_rows(cfg: LeverStudyConfig, prior: ResultSet | None, chosen: str, v2: str | None) -> list[str]:
    res, recs = Path(cfg.results), _online_records(cfg)
    if not recs:
        return []
    lines = ["", f"## Online imitation from the chosen prior ({cfg.online_iterations} iterations each)", "",
             "| online run | embodiment | validation SR [95 % CI] | curve (1/3, 2/3 of the run) | run − prior "
             f"(paired, SR points) | failures ({' / '.join(FAILURE_CAUSES)}) | collisions / episode | ade_near [m] "
             "| core-minutes |", "|---|---|---|---|---|---|---|---|---|"]
    for name, flags in ONLINE.items():
        r = recs.get(name)
        body = "benchmark's robot and camera" if flags else "randomised robot and camera"
        if r is None:
            lines.append(f"| {name} | {body} | not evaluated yet | – | – | – | – | – | – |")
            continue
        curve = [_pct(arm_estimate([c]).mean) for i in range(len(CURVE))
                 if (c := eval_records(res, name, f"v2-{name}-c{i + 1}", "curve")) is not None]
        diff = words(name, f"prior {chosen}", paired_estimate([prior], [r])) if prior is not None else "–"
        lines.append(f"| {name} | {body} | {_ci(r)} | {', '.join(curve) or '–'} | {diff} | {_failures(r)} | "
                     f"{_coll(r)} | {_ade_near(res, name)} | {_minutes(res, name)} |")
    if len(recs) == len(ONLINE):
        a, b = list(ONLINE)[:2]
        lines += ["", "- " + words(b, a, paired_estimate([recs[a]], [recs[b]])),
                  f"- cpu-small-v2's checkpoint (highest validation SR among the prior `prior/{chosen}`, no online "
                  f"phase, and the online runs; ties to the prior): **{v2}**"]
    return lines


def _benchmark_rows(v1: ResultSet, v2: ResultSet, which: str = "The v2 candidate") -> list[str]:
    """v1 and v2 on the same benchmark episodes: SR, SPL, collisions, hard episodes, paired differences."""
    lines = ["", f"## {which} against cpu-small-v1 (all benchmark episodes)", "",
             "| policy | SR [95 % CI] | SPL | collisions / episode | hard episodes SR |", "|---|---|---|---|---|"]
    for name, r in (("cpu-small-v1", v1), ("cpu-small-v2", v2)):
        hard = [x.success for x in r.records if x.difficulty == "hard"]
        lines.append(f"| {name} | {_ci(r)} | {_pct(arm_estimate([r], 'spl').mean)} | {_coll(r)} | "
                     f"{_pct(float(np.mean(hard))) if hard else '–'} ({len(hard)}) |")
    coll = metrics.paired_difference(v1.keys, v1.column("collisions").astype(float), v2.keys,
                                     v2.column("collisions").astype(float))
    lines += ["", "- " + words("v2", "v1", paired_estimate([v1], [v2])),
              f"- collisions / episode: v2 − v1 = {coll.mean:+.2f} [{coll.lo:+.2f}, {coll.hi:+.2f}] "
              f"({'v2 fewer' if coll.hi < 0 else 'v2 more' if coll.lo > 0 else 'the CI includes 0'})"]
    return lines


class _CostPoint(NamedTuple):
    """A checkpoint on the cost curve: its CPU-core-minutes (its path's, datasets included) and records."""

    name: str
    minutes: float
    val: ResultSet | None  # validation records
    bench: ResultSet | None  # benchmark records
    lever: str | None  # the prior's lever (None: an online checkpoint)
    round1_v2: bool  # round 1's v2


def _cost_points(cfg: LeverStudyConfig, path: list[str], chosen: str, v2: str) -> list[_CostPoint]:
    """The chosen prior, every online run's checkpoints (curve checkpoints charged their share of the run's CPU
    time) and every round-2 prior whose path is done."""
    res = Path(cfg.results)
    prior = _path_minutes(res, path[:3])
    bench = benchmark_records(cfg)[1]
    points = [_CostPoint(f"prior/{chosen}", prior, eval_records(res, f"prior/{chosen}", f"v2-prior-{chosen}"),
                         bench if v2 == f"prior/{chosen}" else None, chosen, v2 == f"prior/{chosen}")]
    for name in ONLINE:
        run = _done(res, name)
        for c in run.get("curve", []):
            points.append(_CostPoint(f"{name} {c['name']} ({c['checkpoint']})",
                                     prior + run["core_minutes"] * c["train_seconds"] / run["train_seconds"],
                                     eval_records(res, name, f"v2-{name}-{c['name']}", "curve"), None, None, False))
        if run:
            points.append(_CostPoint(f"{name} ({run.get('checkpoint', 'end')})", prior + run["core_minutes"],
                                     eval_records(res, name, f"v2-{name}"), bench if name == v2 else None, None,
                                     name == v2))
    for lever in ROUND2:  # the offline scale curve: priors on more data, more updates
        minutes = _path_minutes(res, prior_path(lever))
        if minutes is not None:
            points.append(_CostPoint(f"prior/{lever}", minutes,
                                     eval_records(res, f"prior/{lever}", f"v2-prior-{lever}"),
                                     eval_records(res, f"benchmark/v2-{lever}", f"cpu-small-v2-{lever}"), lever, False))
    return points


def _cost_plot(points: list[_CostPoint], shipped: str | None, out: Path) -> None:
    """SR against CPU-core-hours: validation (seed 0, final checkpoint) and, where run, the benchmark."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for kind, field, style in (("validation (seed 0, final checkpoint)", "val", dict(color="0.45", marker="o")),
                               ("benchmark, 800 episodes", "bench", dict(color="tab:orange", marker="s"))):
        pts = [(p.minutes / 60, arm_estimate([getattr(p, field)])) for p in points if getattr(p, field) is not None]
        if pts:
            x = [h for h, _ in pts]
            y = [100 * e.mean for _, e in pts]
            err = [[100 * (e.mean - e.episodes[0]) for _, e in pts], [100 * (e.episodes[1] - e.mean) for _, e in pts]]
            ax.errorbar(x, y, yerr=err, ls="none", capsize=2, label=kind, **style)
    for p in points:
        r = p.bench if p.bench is not None else p.val
        if r is not None and (p.lever == shipped or p.bench is not None):
            ax.annotate(p.name.removeprefix("prior/") + (" (shipped)" if p.lever == shipped else ""),
                        (p.minutes / 60, 100 * arm_estimate([r]).mean), textcoords="offset points", xytext=(5, 4),
                        fontsize=8)
    ax.axhline(70, color="tab:red", ls="--", lw=1, label="the issue's bar on the benchmark (70 %)")
    ax.set_xlabel("CPU-core-hours of the checkpoint's path (datasets included)")
    ax.set_ylabel("SR [%] (95 % CI)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _cost_rows(cfg: LeverStudyConfig, stages: dict[str, Stage], chosen: str, v2: str, shipped: str | None = None,
               plot: Path | None = None) -> list[str]:
    """Training cost in CPU-core-hours (datasets included) and SR against it, validation and benchmark, for
    round 1's v2 path, every online run and every round-2 prior; the shipped v2's path (``shipped``: its lever)
    and the whole recipe as run; with ``plot`` the same as a picture there (linked by its file name)."""
    res = Path(cfg.results)
    path = prior_path(chosen) + ([v2] if v2 in ONLINE else [])
    total = _path_minutes(res, path)
    if total is None:
        return []
    points = _cost_points(cfg, path, chosen, v2)
    lines = ["", "## Training cost and SR against it", "",
             f"Round 1's v2 path: {', '.join(f'`{n}`' for n in path)}; the online runs start from the prior; "
             "round 2's priors are trained from scratch on their own data. CPU time of every command, charged by the "
             "runner.",
             "", "| checkpoint | CPU-core-hours (datasets included) | validation SR [95 % CI] | "
             "benchmark SR [95 % CI] |",
             "|---|---|---|---|"]
    for p in points:
        mark = ("**shipped v2**: " if shipped is not None and p.lever == shipped
                else "round 1's v2: " if p.round1_v2 else "")
        lines.append(f"| {mark}{p.name} | {p.minutes / 60:.2f} | "
                     f"{_ci(p.val) if p.val is not None else 'not evaluated yet'} | "
                     f"{_ci(p.bench) if p.bench is not None else '–'} |")
    every = sum(_done(res, n).get("core_minutes", 0.0) for n in stages)
    lines += [""]
    shipped_minutes = _path_minutes(res, prior_path(shipped)) if shipped is not None else None
    if shipped_minutes is not None:
        lines.append(f"- the shipped v2's training path ({', '.join(f'`{n}`' for n in prior_path(shipped))}): "
                     f"{shipped_minutes / 60:.2f} CPU-core-hours")
    lines.append(f"- round 1's v2 path: {total / 60:.2f} CPU-core-hours; the whole recipe as run (every lever, every "
                 f"online run, every evaluation, v1's benchmark evaluation included): {every / 60:.2f} CPU-core-hours")
    if plot is not None:
        _cost_plot(points, shipped, plot)
        lines += ["", f"![SR against CPU-core-hours]({plot.name})"]
    return lines


def lever_report(cfg: LeverStudyConfig, stages: dict[str, Stage], rounds: tuple[str, ...] = (),
                 shipped: str | None = None, plot: Path | None = None) -> str:
    """Markdown: every lever's validation SR, its paired difference to ``base``, the choice, the online
    runs' curves and final validation SR, later rounds' sections (``rounds``: their markdown lines), v2
    against v1 on the benchmark, the cost (``shipped``: the shipped v2's lever; ``plot``: where the cost
    picture goes); from committed records only."""
    res = Path(cfg.results)
    lines = ["# cpu-small-v2: the recipe's levers, measured", "",
             f"Generated by `python benchmarks/recipe_cpu_small_v2.py --stage report` from `{cfg.results}/`. "
             f"Levers are compared on `{cfg.validation}` (training-range scenes no arm trains on), paired; the "
             f"benchmark (`{cfg.benchmark}`) is used once, for v2 against v1. Inference everywhere: "
             f"{EVAL_INFERENCE}. ade_near: the last held-out open-loop error of the plan's first metre "
             "(`diag/ade_near` of the training run).", ""]
    recs = _prior_records(cfg)
    lines += _lever_rows(cfg, recs)
    chosen, v2 = chosen_lever(cfg), chosen_v2(cfg)
    lines += ["", f"Chosen (highest validation SR, ties to the simpler): **{chosen or 'not yet'}**."]
    if chosen:
        lines += _online_rows(cfg, recs.get(chosen), chosen, v2)
    lines += _round2_rows(cfg, recs.get("recovery"))
    lines += _seed_rows(cfg)
    lines += _v1_validation_rows(cfg, recs.get("recovery"))
    lines += list(rounds)
    v1_recs, v2_recs = benchmark_records(cfg)
    if v1_recs is not None and v2_recs is not None:
        lines += _benchmark_rows(v1_recs, v2_recs)
    r2 = round2_candidate(cfg)
    r2_recs = eval_records(res, f"benchmark/v2-{r2}", f"cpu-small-v2-{r2}") if r2 else None
    if v1_recs is not None and r2_recs is not None:
        lines += _benchmark_rows(v1_recs, r2_recs, f"Round 2's candidate (`prior/{r2}`)")
    if chosen and v2:
        lines += _cost_rows(cfg, stages, chosen, v2, shipped, plot)
    lines += ["", "## Commands", "", "```"]
    for name in stages:
        lines += _done(res, name).get("commands", [])
    lines += ["```", ""]
    return "\n".join(lines)
