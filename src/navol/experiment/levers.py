"""The cpu-small-v2 recipe: levers measured against a baseline prior, the best one continued online.

Every arm is trained here from scratch on the benchmark family's training pool (procedural seeds
0–39, as cpu-small-v1) with the same number of updates (cpu-small-v1's: ``LeverStudyConfig``), and
compared with the others **on a validation set** (``benchmarks/navol-val-v1``: 200 episodes on
training-range scenes no arm trains on), paired, before the benchmark is looked at:

- ``base`` — the cpu-small-v1 recipe's prior: DART expert data (32 envs × 1500 steps, ±45° heading
  noise, 40 s episodes, start yaw ±90°), offline pretraining with the encoder trained;
- ``recovery`` — the data's episodes start in a contact state with probability ``contact_prob``
  (against an obstacle, facing it: :class:`navol.nav.sampler.EpisodeSamplerConfig`) and the expert's
  labels are limited to ``max_bearing_deg`` (:mod:`navol.nav.bearing_limit`), so the labels from a
  wall are ones the benchmark's tracker executes (issue: "make sure the expert's label from a
  wall-contact state is one that the tracker can execute");
- ``rays`` — the base data, the policy also predicting the clearance rays of every sample from its
  visual tokens (:mod:`navol.nav.clearance_rays`; an auxiliary loss that trains the encoder);
- ``recovery-rays`` — both.

Both datasets carry the clearance rays (an extra field; collecting them draws no random number), so
``base`` and ``rays`` train on the same samples. The lever with the highest validation SR
(``choose_lever``; ties go to the simpler) is continued online (the v1 recipe's replay rule on its
own data, the recovery flags in the online env when chosen); its checkpoint is cpu-small-v2's
candidate, evaluated once on all 800 benchmark episodes beside cpu-small-v1 with the same inference.

Stages run on :class:`navol.experiment.runner.StageRunner` (resumable, the CPU time of every command charged);
``benchmarks/recipe_cpu_small_v2.py`` is the command line.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from navol.bench.failures import FAILURE_CAUSES, count_failures
from navol.bench.records import ResultSet
from navol.config import check_range
from navol.experiment.plan import (EVAL_INFERENCE, TARGET_POOL, ExperimentConfig, Stage, Step, _collect, _eval,
                                   _merge, _offline, _online, heldout_stage, stage_dir)
from navol.experiment.report import eval_records
from navol.experiment.statistics import arm_estimate, paired_estimate, words

__all__ = ["LeverStudyConfig", "LEVERS", "build_lever_stages", "choose_lever", "chosen_lever", "lever_report",
           "V1_CHECKPOINT"]

#: lever -> (dataset, auxiliary clearance-ray loss)
LEVERS: dict[str, tuple[str, bool]] = {"base": ("base", False), "recovery": ("recovery", False),
                                       "rays": ("base", True), "recovery-rays": ("recovery", True)}
#: the shipped policy v2 is compared with
V1_CHECKPOINT = "checkpoints/cpu-small-v1"
#: learning-curve points of the online stage (fractions of its training time), evaluated on validation
CURVE = (1 / 3, 2 / 3)


@dataclass(frozen=True)
class LeverStudyConfig:
    """Where the recipe lives, its levers' settings and budgets (numbers of updates, so that every lever
    gets the same work whatever the machine's speed; the CPU time each used is charged and reported)."""

    results: str = "results/cpu-small-v2"  # committed artifacts, one directory per stage
    work: str = "runs/cpu-small-v2"  # scratch: datasets and run directories (regenerated from seeds)
    validation: str = "benchmarks/navol-val-v1"  # where levers are compared (not the benchmark)
    benchmark: str = "benchmarks/navol-procedural-v1"  # v2 against v1, once, at the end
    seed: int = 0  # training seed of every arm
    data_seed: int = 3000  # episode seed of both datasets (the same scene schedule)
    data_envs: int = 32  # DART collection envs
    data_steps: int = 1500  # DART collection steps (32 x 1500 = 48k samples)
    prior_steps: int = 3882  # offline pretraining per lever, optimiser steps (cpu-small-v1's prior made 3882)
    online_iterations: int = 329  # online imitation from the chosen prior, iterations (v1's two phases: 164 + 165)
    rays: int = 16  # clearance rays per sample (over 180 deg, clipped at 3 m)
    contact_prob: float = 0.25  # recovery: share of episodes that start in a contact state
    max_bearing_deg: float = 100.0  # recovery: label bearing limit
    eval_envs: int = 128  # evaluation envs in all
    eval_workers: int = 2  # evaluation processes (one core each)

    def __post_init__(self) -> None:
        check_range(self, "seed", 0)
        check_range(self, "data_seed", 0)
        check_range(self, "data_envs", 1)
        check_range(self, "data_steps", 1)
        check_range(self, "prior_steps", 1)
        check_range(self, "online_iterations", 1)
        check_range(self, "rays", 1)
        check_range(self, "contact_prob", 0.0, 1.0)
        check_range(self, "max_bearing_deg", 0.0, 180.0, lo_open=True)
        check_range(self, "eval_envs", 1)
        check_range(self, "eval_workers", 1)

    def experiment(self, benchmark: str) -> ExperimentConfig:
        """The :class:`ExperimentConfig` view the shared step builders read (paths, sizes, benchmark)."""
        return ExperimentConfig(results=self.results, work=self.work, benchmark=benchmark, seeds=(self.seed,),
                                data_envs=self.data_envs, data_steps=self.data_steps, eval_envs=self.eval_envs,
                                eval_workers=self.eval_workers)

    def recovery_flags(self) -> tuple[str, ...]:
        """Env flags of the recovery lever (collection and online)."""
        return ("--env.sampler.contact-start-prob", f"{self.contact_prob:g}",
                "--env.expert.max-bearing-deg", f"{self.max_bearing_deg:g}")


def choose_lever(val_sr: dict[str, float]) -> str:
    """The lever with the highest validation SR; a tie goes to the one listed first in LEVERS (simpler)."""
    order = [k for k in LEVERS if k in val_sr]
    if not order:
        raise ValueError("choose_lever: no lever has a validation result")
    return max(order, key=lambda k: (val_sr[k], -order.index(k)))


def _with(step: Step, extra: tuple[str, ...]) -> Step:
    return dataclasses.replace(step, argv=_merge(step.argv, extra))


def _policy_eval(cfg: LeverStudyConfig, stage: str, name: str, benchmark: str, ck: Path, label: str, jobs: int,
                 curve_of: str = "", keep: bool = True, trajectories: bool = False) -> Stage:
    """``eval:<name>`` (records in ``<name>/eval``): checkpoint ``ck`` (and ``curve_of``'s learning-curve
    checkpoints) on ``benchmark``, after stage ``stage``; ``keep``: the checkpoint stays committed;
    ``trajectories``: the final evaluation keeps the executed paths (the failure pictures are drawn from them)."""
    exp, res = cfg.experiment(benchmark), Path(cfg.results)
    steps = [_eval(exp, "final", [(label, f"policy:{ck}@{EVAL_INFERENCE}")], res / name / "eval", jobs,
                   trajectories=trajectories)]
    for i, _ in enumerate(CURVE if curve_of else ()):
        c = res / curve_of / "curve" / f"c{i + 1}"
        steps.append(_eval(exp, f"curve-{i + 1}", [(f"{label}-c{i + 1}", f"policy:{c}@{EVAL_INFERENCE}")],
                           res / name / "eval" / "curve", jobs))
    return Stage(f"eval:{name}", name.split("/")[0], cfg.seed, tuple(steps), needs=(stage,) if stage else (),
                 commit_checkpoint=keep)


def build_lever_stages(cfg: LeverStudyConfig, chosen: str | None, jobs: int = 1) -> dict[str, Stage]:
    """Every stage of the recipe by name; the online stage and v2's evaluations exist once ``chosen`` (the
    lever picked on validation, :func:`choose_lever`) is known; v1's benchmark evaluation always."""
    work, res = Path(cfg.work), Path(cfg.results)
    threads = ("--env.renderer.num-threads", "1", "--env.walkable.num-threads", "1") if jobs > 1 else ()
    exp = cfg.experiment(cfg.validation)
    rays = ("--rays.num-rays", str(cfg.rays))
    out: dict[str, Stage] = {"heldout": heldout_stage(work, threads)}
    for data in ("base", "recovery"):
        extra = rays + (cfg.recovery_flags() if data == "recovery" else ())
        step = _with(_collect(exp, work / "data" / data, cfg.data_seed, TARGET_POOL, threads), extra)
        out[f"data/{data}"] = Stage(f"data/{data}", "data", cfg.seed, (step,))
    for lever, (data, aux) in LEVERS.items():
        name = f"prior/{lever}"
        train = _offline(exp, work / "data" / data, "scratch", cfg.seed, work / "prior" / lever / "train", None,
                         steps=cfg.prior_steps)
        if aux:
            train = _with(train, ("--aux-rays", "true"))
        out[name] = Stage(name, "prior", cfg.seed, (train,), needs=("heldout", f"data/{data}"),
                          checkpoint_from="train")
        out[f"eval:{name}"] = _policy_eval(cfg, name, name, cfg.validation, res / name / "checkpoint",
                                           f"v2-prior-{lever}", jobs)
    v1 = _policy_eval(cfg, "", "benchmark/v1", cfg.benchmark, Path(V1_CHECKPOINT), "cpu-small-v1", jobs,
                      trajectories=True)  # needs no lever: v1's failures are labelled before v2 exists
    out[v1.name] = v1
    if chosen is None:
        return out
    data, _ = LEVERS[chosen]
    online = _online(exp, str(res / f"prior/{chosen}" / "checkpoint"), cfg.seed, work / "online" / "train",
                     "replay", work / "data" / data, cfg.recovery_flags() if data == "recovery" else (), threads,
                     keep=100000, iterations=cfg.online_iterations)
    out["online"] = Stage("online", "online", cfg.seed, (online,), needs=(f"prior/{chosen}",),
                          checkpoint_from="train", commit_checkpoint=True, curve=CURVE)
    out["eval:online"] = _policy_eval(cfg, "online", "online", cfg.validation, res / "online" / "checkpoint",
                                      "v2-online", jobs, curve_of="online")
    v2 = _policy_eval(cfg, "online", "benchmark/v2", cfg.benchmark, res / "online" / "checkpoint", "cpu-small-v2",
                      jobs, trajectories=True)
    out[v2.name] = v2
    return out


def _prior_records(cfg: LeverStudyConfig) -> dict[str, ResultSet]:
    out = {lv: eval_records(Path(cfg.results), f"prior/{lv}", f"v2-prior-{lv}") for lv in LEVERS}
    return {k: v for k, v in out.items() if v is not None}


def chosen_lever(cfg: LeverStudyConfig) -> str | None:
    """The lever :func:`choose_lever` picks once every prior is evaluated on validation (else None)."""
    recs = _prior_records(cfg)
    if len(recs) < len(LEVERS):
        return None
    return choose_lever({k: arm_estimate([r]).mean for k, r in recs.items()})


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _failures(r: ResultSet) -> str:
    """Failure counts by cause (navol.bench.failures), in the order of the table's header."""
    return " / ".join(str(n) for n in count_failures(x.failure for x in r.records).values())


def lever_report(cfg: LeverStudyConfig, stages: dict[str, Stage]) -> str:
    """Markdown: every lever's validation SR, its paired difference to ``base``, the choice, the online
    stage's curve and final validation SR, v2 against v1 on the benchmark; from committed records only."""
    res = Path(cfg.results)
    lines = ["# cpu-small-v2: the recipe's levers, measured", "",
             f"Generated by `python benchmarks/recipe_cpu_small_v2.py --stage report` from `{cfg.results}/`. "
             f"Levers are compared on `{cfg.validation}` (training-range scenes no arm trains on), paired; the "
             f"benchmark (`{cfg.benchmark}`) is used once, for v2 against v1. Inference everywhere: "
             f"{EVAL_INFERENCE}.", "",
             f"## Levers (offline priors from scratch, {cfg.prior_steps} optimiser steps each)", "",
             "| lever | data | clearance-ray loss | validation SR [95 % CI] | lever − base (paired, SR points) |"
             f" failures ({' / '.join(FAILURE_CAUSES)}) | core-minutes |",
             "|---|---|---|---|---|---|---|"]
    recs = _prior_records(cfg)
    base = recs.get("base")
    for lever, (data, aux) in LEVERS.items():
        r = recs.get(lever)
        if r is None:
            lines.append(f"| {lever} | {data} | {'yes' if aux else 'no'} | not evaluated yet | – | – | – |")
            continue
        est = arm_estimate([r])
        diff = words(lever, "base", paired_estimate([base], [r])) if base is not None and lever != "base" else (
            "reference" if lever == "base" else "–")
        done = stage_dir(res, f"prior/{lever}") / "DONE"
        minutes = json.loads(done.read_text()).get("core_minutes", "–") if done.is_file() else "–"
        lines.append(f"| {lever} | {data} | {'yes' if aux else 'no'} | {_pct(est.mean)} "
                     f"[{_pct(est.episodes[0])}, {_pct(est.episodes[1])}] | {diff} | {_failures(r)} | {minutes} |")
    chosen = chosen_lever(cfg)
    lines += ["", f"Chosen (highest validation SR, ties to the simpler): **{chosen or 'not yet'}**."]
    online = eval_records(res, "online", "v2-online")
    if online is not None:
        lines += ["", "## Online imitation from the chosen prior", ""]
        curve = [(f"c{i + 1}", r) for i in range(len(CURVE))
                 if (r := eval_records(res, "online", f"v2-online-c{i + 1}", "curve")) is not None]
        pts = [f"{name}: {_pct(arm_estimate([r]).mean)}" for name, r in curve]
        lines.append(f"- validation SR {_pct(arm_estimate([online]).mean)} (curve: {', '.join(pts) or '–'})")
        if chosen and chosen in recs:
            lines.append("- " + words("online", f"prior {chosen}", paired_estimate([recs[chosen]], [online])))
    v1, v2 = eval_records(res, "benchmark/v1", "cpu-small-v1"), eval_records(res, "benchmark/v2", "cpu-small-v2")
    if v1 is not None and v2 is not None:
        e1, e2 = arm_estimate([v1]), arm_estimate([v2])
        lines += ["", "## cpu-small-v2 against cpu-small-v1 (all benchmark episodes)", "",
                  f"- v1 {_pct(e1.mean)} [{_pct(e1.episodes[0])}, {_pct(e1.episodes[1])}] SR, "
                  f"v2 {_pct(e2.mean)} [{_pct(e2.episodes[0])}, {_pct(e2.episodes[1])}] SR",
                  "- " + words("v2", "v1", paired_estimate([v1], [v2]))]
    lines += ["", "## Commands", "", "```"]
    for name in stages:
        done = stage_dir(res, name) / "DONE"
        if done.is_file():
            lines += json.loads(done.read_text()).get("commands", [])
    lines += ["```", ""]
    return "\n".join(lines)
