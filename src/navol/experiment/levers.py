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
own data, the recovery flags in the online env when chosen) in two embodiments (``ONLINE``):

- ``online`` — the training envs' randomised robot and camera (agent radius 0.15–0.3 m, camera
  height 0.25–1.25 m and pitch −30–0°), as the data and the experiment's N;
- ``online-fixed`` — the benchmark's robot and camera (radius 0.25 m, camera 0.3 m, pitch 0°), as
  cpu-small-v1's last phase (``online-replay-2-fixed``). A policy does not know its radius: labels
  planned for a 0.15 m robot pass closer to walls than the benchmark's robot can.

cpu-small-v2 is the checkpoint with the highest validation SR among the chosen prior (no online phase)
and the online runs (``choose_v2``; ties to the prior, then to ``online``), evaluated once on all 800
benchmark episodes beside cpu-small-v1 with the same inference. (The prior became a candidate after both
online runs had scored below it on validation; the benchmark had not been run for any of them.)

Round 2 (``ROUND2``) measures variants of round 1's choice against it on validation: ``recovery-fixed``
(its data collected in the benchmark's robot and camera), ``recovery-2x`` and ``recovery-4x`` (twice and
four times the data and the updates: scale), ``recovery-contact50`` (half the episodes start in contact, not
a quarter), ``recovery-dart90`` (DART heading noise up to 90°, not 45°: more states off the expert's
path), ``recovery-mem4`` (recovery's data, the policy seeing 4 RGB frames 7 control steps = 1.05 s apart,
not the current frame only), ``recovery-patch8`` (recovery's data, RGB and depth tokens of 8 px: 8 × 8 per
image, not 4 × 4), ``recovery-ctg`` (recovery's samples with the expert's cost-to-go probes,
:mod:`navol.nav.cost_to_go`, which the policy also learns to predict from its visual and goal tokens) and
``recovery-ema`` (recovery's data and updates, the prior saved as the running average of its weights,
:mod:`navol.train.weight_average`) and ``recovery-cosine`` (recovery's data and updates, the learning
rate annealed to 0 on a half cosine, :mod:`navol.train.lr_schedule`, not constant) — the last five train the
prior otherwise (``PRIOR_FLAGS``); none changes
round 1's choice or its online runs.
``SEEDS`` trains some priors again with another training seed on the same data; where a round-2 lever
has both seeds it is compared with recovery over both.

Stages run on :class:`navol.experiment.runner.StageRunner` (resumable, the CPU time of every command charged);
``benchmarks/recipe_cpu_small_v2.py`` is the command line.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navol.bench import metrics
from navol.bench.failures import FAILURE_CAUSES, count_failures
from navol.bench.records import ResultSet
from navol.config import check_range
from navol.experiment.plan import (EVAL_INFERENCE, TARGET_POOL, ExperimentConfig, Stage, Step, _collect, _eval,
                                   _merge, _offline, _online, heldout_stage, stage_dir)
from navol.experiment.report import eval_records
from navol.experiment.statistics import arm_estimate, paired_estimate, words

__all__ = ["LeverStudyConfig", "LEVERS", "ONLINE", "ROUND2", "PRIOR_FLAGS", "SEEDS", "FIXED", "build_lever_stages",
           "choose_lever", "choose_v2", "chosen_lever", "chosen_v2", "round2_candidate", "benchmark_records",
           "lever_report", "V1_CHECKPOINT"]

#: lever -> (dataset, auxiliary clearance-ray loss)
LEVERS: dict[str, tuple[str, bool]] = {"base": ("base", False), "recovery": ("recovery", False),
                                       "rays": ("base", True), "recovery-rays": ("recovery", True)}
#: the benchmark's embodiment (navol-procedural-v1's manifest: agent radius 0.25 m, camera 0.3 m high,
#: pitch 0 deg, which the env's defaults are) instead of the training envs' randomised robot and camera
FIXED = ("--env.randomize.agent-size", "false", "--env.randomize.camera-height", "false",
         "--env.randomize.camera-pitch", "false")
#: online run -> its env flags beside the chosen lever's
ONLINE: dict[str, tuple[str, ...]] = {"online": (), "online-fixed": FIXED}
#: round 2, variants of round 1's choice (recovery) measured against it: lever -> (dataset, prior updates
#: and dataset size as multiples of round 1's)
ROUND2: dict[str, tuple[str, int]] = {"recovery-fixed": ("recovery-fixed", 1), "recovery-2x": ("recovery-2x", 2),
                                       "recovery-4x": ("recovery-4x", 4),
                                       "recovery-contact50": ("recovery-contact50", 1),
                                       "recovery-dart90": ("recovery-dart90", 1),
                                       "recovery-mem4": ("recovery", 1), "recovery-patch8": ("recovery", 1),
                                       "recovery-ctg": ("recovery-ctg", 1), "recovery-ema": ("recovery", 1),
                                       "recovery-cosine": ("recovery", 1)}
#: round-2 levers whose prior trains otherwise (a memory, a token grid, an auxiliary head, a weight average):
#: lever -> its extra offline-training flags
PRIOR_FLAGS: dict[str, tuple[str, ...]] = {"recovery-mem4": ("--memory-size", "4", "--memory-stride", "7"),
                                           "recovery-patch8": ("--patch", "8"), "recovery-ctg": ("--aux-ctg", "true"),
                                           "recovery-ema": ("--ema-power", "0.75"),
                                           "recovery-cosine": ("--lr-schedule", "cosine")}
#: training-seed spread: a lever's prior again with another training seed (same data) -> (lever, seed)
SEEDS: dict[str, tuple[str, int]] = {"base-seed1": ("base", 1), "recovery-seed1": ("recovery", 1),
                                     "base-seed2": ("base", 2), "recovery-seed2": ("recovery", 2),
                                     "base-seed3": ("base", 3), "recovery-seed3": ("recovery", 3),
                                     "recovery-contact50-seed1": ("recovery-contact50", 1),
                                     "recovery-dart90-seed1": ("recovery-dart90", 1),
                                     "recovery-mem4-seed1": ("recovery-mem4", 1),
                                     "recovery-patch8-seed1": ("recovery-patch8", 1),
                                     "recovery-ctg-seed1": ("recovery-ctg", 1),
                                     "recovery-ema-seed1": ("recovery-ema", 1),
                                     "recovery-cosine-seed1": ("recovery-cosine", 1),
                                     "recovery-cosine-seed2": ("recovery-cosine", 2),
                                     "recovery-cosine-seed3": ("recovery-cosine", 3)}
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
    contact_prob_high: float = 0.5  # recovery-contact50: that share, doubled
    dart_deg_high: float = 90.0  # recovery-dart90: DART heading noise bound [deg] (every other dataset: 45)
    max_bearing_deg: float = 100.0  # recovery: label bearing limit
    ctg_bearings: int = 16  # recovery-ctg: cost-to-go probe directions (all round, 1 m moves)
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
        check_range(self, "contact_prob_high", 0.0, 1.0)
        check_range(self, "dart_deg_high", 0.0, 180.0)
        check_range(self, "max_bearing_deg", 0.0, 180.0, lo_open=True)
        check_range(self, "ctg_bearings", 1)
        check_range(self, "eval_envs", 1)
        check_range(self, "eval_workers", 1)

    def experiment(self, benchmark: str) -> ExperimentConfig:
        """The :class:`ExperimentConfig` view the shared step builders read (paths, sizes, benchmark)."""
        return ExperimentConfig(results=self.results, work=self.work, benchmark=benchmark, seeds=(self.seed,),
                                data_envs=self.data_envs, data_steps=self.data_steps, eval_envs=self.eval_envs,
                                eval_workers=self.eval_workers)

    def recovery_flags(self, contact_prob: float | None = None) -> tuple[str, ...]:
        """Env flags of the recovery lever (collection and online); ``contact_prob``: another start share."""
        p = self.contact_prob if contact_prob is None else contact_prob
        return ("--env.sampler.contact-start-prob", f"{p:g}",
                "--env.expert.max-bearing-deg", f"{self.max_bearing_deg:g}")

    def dataset(self, name: str) -> tuple[tuple[str, ...], int]:
        """A dataset's collection flags beside the common ones, and its number of collection steps."""
        flags = {"base": (), "recovery": self.recovery_flags(), "recovery-fixed": self.recovery_flags() + FIXED,
                 "recovery-2x": self.recovery_flags(), "recovery-4x": self.recovery_flags(),
                 "recovery-contact50": self.recovery_flags(self.contact_prob_high),
                 "recovery-dart90": self.recovery_flags() + ("--noise.max-deg", f"{self.dart_deg_high:g}"),
                 "recovery-ctg": self.recovery_flags() + ("--ctg.num-bearings", str(self.ctg_bearings))}[name]
        scale = next((k for lv, (d, k) in ROUND2.items() if d == name), 1)
        return flags, self.data_steps * scale


def _best(val_sr: dict[str, float], listed: dict, what: str) -> str:
    order = [k for k in listed if k in val_sr]
    if not order:
        raise ValueError(f"{what}: no candidate has a validation result")
    return max(order, key=lambda k: (val_sr[k], -order.index(k)))


def choose_lever(val_sr: dict[str, float]) -> str:
    """The lever with the highest validation SR; a tie goes to the one listed first in LEVERS (simpler)."""
    return _best(val_sr, LEVERS, "choose_lever")


def choose_v2(val_sr: dict[str, float]) -> str:
    """cpu-small-v2's stage: the highest validation SR among the chosen prior (``prior/<lever>``, no online
    phase) and the online runs; a tie goes to the prior, then to the run listed first in ONLINE."""
    return _best(val_sr, [k for k in val_sr if k.startswith("prior/")] + list(ONLINE), "choose_v2")


def _lever_spec(lever: str) -> tuple[str, tuple[str, ...], int]:
    """A prior's (dataset, offline-training flags beside the common ones, updates as a multiple of
    ``prior_steps``); a SEEDS entry is its lever's."""
    lever = SEEDS.get(lever, (lever, 0))[0]
    if lever in LEVERS:
        data, aux = LEVERS[lever]
        return data, ("--aux-rays", "true") if aux else (), 1
    data, scale = ROUND2[lever]
    return data, PRIOR_FLAGS.get(lever, ()), scale


def _with(step: Step, extra: tuple[str, ...]) -> Step:
    return dataclasses.replace(step, argv=_merge(step.argv, extra))


def _policy_eval(cfg: LeverStudyConfig, stage: str, name: str, benchmark: str, ck: Path, label: str, jobs: int,
                 curve_of: str = "", keep: bool = True, trajectories: bool = False,
                 inference: str = EVAL_INFERENCE) -> Stage:
    """``eval:<name>`` (records in ``<name>/eval``): checkpoint ``ck`` (and ``curve_of``'s learning-curve
    checkpoints) on ``benchmark`` with ``inference`` (``policy:DIR@`` options), after stage ``stage``;
    ``keep``: the checkpoint stays committed; ``trajectories``: the final evaluation keeps the executed paths
    (the failure pictures are drawn from them)."""
    exp, res = cfg.experiment(benchmark), Path(cfg.results)
    steps = [_eval(exp, "final", [(label, f"policy:{ck}@{inference}")], res / name / "eval", jobs,
                   trajectories=trajectories)]
    for i, _ in enumerate(CURVE if curve_of else ()):
        c = res / curve_of / "curve" / f"c{i + 1}"
        steps.append(_eval(exp, f"curve-{i + 1}", [(f"{label}-c{i + 1}", f"policy:{c}@{EVAL_INFERENCE}")],
                           res / name / "eval" / "curve", jobs))
    return Stage(f"eval:{name}", name.split("/")[0], cfg.seed, tuple(steps), needs=(stage,) if stage else (),
                 commit_checkpoint=keep)


def build_lever_stages(cfg: LeverStudyConfig, chosen: str | None, jobs: int = 1,
                       v2: str | None = None, r2: str | None = None) -> dict[str, Stage]:
    """Every stage of the recipe by name; the online runs and their evaluations exist once ``chosen`` (the
    lever picked on validation, :func:`choose_lever`) is known, v2's benchmark evaluation once ``v2`` (the
    stage whose checkpoint is v2, picked on validation, :func:`choose_v2`) is; v1's benchmark evaluation
    always; round 2's candidate's (``r2``, :func:`round2_candidate`) once it is known."""
    work, res = Path(cfg.work), Path(cfg.results)
    threads = ("--env.renderer.num-threads", "1", "--env.walkable.num-threads", "1") if jobs > 1 else ()
    exp = cfg.experiment(cfg.validation)
    rays = ("--rays.num-rays", str(cfg.rays))
    out: dict[str, Stage] = {"heldout": heldout_stage(work, threads)}
    for data in ("base", "recovery", *(d for d, _ in ROUND2.values())):
        flags, steps = cfg.dataset(data)
        step = _with(_collect(exp, work / "data" / data, cfg.data_seed, TARGET_POOL, threads),
                     rays + flags + ("--num-steps", str(steps)))
        out[f"data/{data}"] = Stage(f"data/{data}", "data", cfg.seed, (step,))
    for lever in (*LEVERS, *ROUND2, *SEEDS):
        data, flags, scale = _lever_spec(lever)
        name, seed = f"prior/{lever}", SEEDS.get(lever, ("", cfg.seed))[1]
        train = _with(_offline(exp, work / "data" / data, "scratch", seed, work / "prior" / lever / "train", None,
                               steps=cfg.prior_steps * scale), flags)
        out[name] = Stage(name, "prior", seed, (train,), needs=("heldout", f"data/{data}"), checkpoint_from="train")
        out[f"eval:{name}"] = _policy_eval(cfg, name, name, cfg.validation, res / name / "checkpoint",
                                           f"v2-prior-{lever}", jobs)
    v1 = _policy_eval(cfg, "", "benchmark/v1", cfg.benchmark, Path(V1_CHECKPOINT), "cpu-small-v1", jobs,
                      trajectories=True)  # needs no lever: v1's failures are labelled before v2 exists
    out[v1.name] = v1
    val1 = _policy_eval(cfg, "", "validation/v1", cfg.validation, Path(V1_CHECKPOINT), "cpu-small-v1", jobs)
    out[val1.name] = val1  # the shipped policy where the levers are compared: a reference row
    if r2 is not None:
        ev = _policy_eval(cfg, f"prior/{r2}", f"benchmark/v2-{r2}", cfg.benchmark, res / f"prior/{r2}" / "checkpoint",
                          f"cpu-small-v2-{r2}", jobs, trajectories=True)
        out[ev.name] = ev
    if chosen is None:
        return out
    data, _ = LEVERS[chosen]
    env = cfg.recovery_flags() if data == "recovery" else ()
    for name, flags in ONLINE.items():
        step = _online(exp, str(res / f"prior/{chosen}" / "checkpoint"), cfg.seed, work / name / "train",
                       "replay", work / "data" / data, env + flags, threads, keep=100000,
                       iterations=cfg.online_iterations)
        out[name] = Stage(name, "online", cfg.seed, (step,), needs=(f"prior/{chosen}",), checkpoint_from="train",
                          commit_checkpoint=True, curve=CURVE)
        out[f"eval:{name}"] = _policy_eval(cfg, name, name, cfg.validation, res / name / "checkpoint",
                                           f"v2-{name}", jobs, curve_of=name)
    if v2 is None:
        return out
    ev = _policy_eval(cfg, v2, "benchmark/v2", cfg.benchmark, res / v2 / "checkpoint", "cpu-small-v2", jobs,
                      trajectories=True)
    out[ev.name] = ev
    return out


def _validation_records(cfg: LeverStudyConfig, stages: dict[str, str]) -> dict[str, ResultSet]:
    """Validation records of each candidate, by name (``stages``: name -> its stage), where evaluated."""
    out = {k: eval_records(Path(cfg.results), st, f"v2-{st.replace('/', '-')}") for k, st in stages.items()}
    return {k: v for k, v in out.items() if v is not None}


def _prior_records(cfg: LeverStudyConfig) -> dict[str, ResultSet]:
    return _validation_records(cfg, {lv: f"prior/{lv}" for lv in LEVERS})


def _online_records(cfg: LeverStudyConfig) -> dict[str, ResultSet]:
    return _validation_records(cfg, {name: name for name in ONLINE})


def _choice(recs: dict[str, ResultSet], listed: dict, choose) -> str | None:
    if len(recs) < len(listed):
        return None
    return choose({k: arm_estimate([r]).mean for k, r in recs.items()})


def chosen_lever(cfg: LeverStudyConfig) -> str | None:
    """The lever :func:`choose_lever` picks once every prior is evaluated on validation (else None)."""
    return _choice(_prior_records(cfg), LEVERS, choose_lever)


def _v2_candidates(chosen: str) -> dict[str, str]:
    return {f"prior/{chosen}": f"prior/{chosen}", **{name: name for name in ONLINE}}


def chosen_v2(cfg: LeverStudyConfig) -> str | None:
    """The stage :func:`choose_v2` picks once the chosen prior and every online run are evaluated on
    validation (else None)."""
    chosen = chosen_lever(cfg)
    if chosen is None:
        return None
    cands = _v2_candidates(chosen)
    return _choice(_validation_records(cfg, cands), cands, choose_v2)


def _records_by_seed(cfg: LeverStudyConfig, levers) -> dict[str, dict[int, ResultSet]]:
    """Each lever's validation records by training seed, where evaluated: ``cfg.seed``'s from ``prior/<lever>``,
    the others from its SEEDS entries (in SEEDS order)."""
    names = {lv: (lv, cfg.seed) for lv in levers}
    names.update({n: (lv, seed) for n, (lv, seed) in SEEDS.items() if lv in names})
    out: dict[str, dict[int, ResultSet]] = {lv: {} for lv in levers}
    for name, r in _validation_records(cfg, {n: f"prior/{n}" for n in names}).items():
        lever, seed = names[name]
        out[lever][seed] = r
    return out


def _two_seeds(cfg: LeverStudyConfig, by_seed: dict[str, dict[int, ResultSet]],
               lever: str) -> list[ResultSet] | None:
    """A lever's validation records at seed ``cfg.seed`` and at its first SEEDS entry's seed, or None until both
    exist."""
    again = next((seed for lv, seed in SEEDS.values() if lv == lever), None)
    recs = by_seed.get(lever, {})
    return [recs[cfg.seed], recs[again]] if cfg.seed in recs and again in recs else None


def round2_candidate(cfg: LeverStudyConfig) -> str | None:
    """Round 2's v2 candidate, by a rule fixed before its results were seen: among the round-2 levers trained
    at two seeds, the one whose difference to recovery over both seeds has a paired 95 % CI above 0 (the
    highest mean if several); None while any of them or recovery lacks a seed, or when none qualifies."""
    levers = [lv for lv in ROUND2 if any(x == lv for x, _ in SEEDS.values())]
    by_seed = _records_by_seed(cfg, ["recovery", *levers])
    ref = _two_seeds(cfg, by_seed, "recovery")
    both = {lv: _two_seeds(cfg, by_seed, lv) for lv in levers}
    if ref is None or any(v is None for v in both.values()):
        return None
    est = {lv: paired_estimate(ref, recs) for lv, recs in both.items()}
    above = [lv for lv in levers if est[lv].episodes[0] > 0]
    return max(above, key=lambda lv: (est[lv].mean, -levers.index(lv))) if above else None


def benchmark_records(cfg: LeverStudyConfig) -> tuple[ResultSet | None, ResultSet | None]:
    """cpu-small-v1's and the v2 candidate's records on the benchmark (None where not evaluated yet)."""
    res = Path(cfg.results)
    return eval_records(res, "benchmark/v1", "cpu-small-v1"), eval_records(res, "benchmark/v2", "cpu-small-v2")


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


def _minutes(res: Path, stage: str) -> str:
    return str(_done(res, stage).get("core_minutes", "–"))


def _coll(r: ResultSet) -> str:
    return f"{np.mean([x.collisions for x in r.records]):.2f}"


def _ci(r: ResultSet) -> str:
    est = arm_estimate([r])
    return f"{_pct(est.mean)} [{_pct(est.episodes[0])}, {_pct(est.episodes[1])}]"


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
             "`recovery-4x`: twice and four times the data and the updates (scale); `recovery-contact50`: half the "
             "episodes start in contact (recovery: a quarter); `recovery-dart90`: DART heading noise up to 90° "
             "(recovery: 45°); `recovery-mem4`: recovery's data, the policy sees 4 RGB frames 1.05 s apart (7 "
             "control steps; recovery: the current frame only); `recovery-patch8`: recovery's data, RGB and depth "
             "tokens of 8 px (8 × 8 per image; recovery: 16 px, 4 × 4); `recovery-ctg`: recovery's samples with "
             f"the expert's cost-to-go probes ({cfg.ctg_bearings} directions all round, the gain on the goal of a "
             "1 m straight move, blocked = losing it), which the policy also predicts from its visual and goal "
             "tokens (an auxiliary loss); `recovery-ema`: recovery's data and updates, the prior saved as the "
             "exponential moving average of its weights (decay 1 − (1 + step)^−0.75, diffusion_policy's; "
             "recovery: the last step's weights); `recovery-cosine`: recovery's data and updates, the learning rate "
             "annealed from 5e-4 to 0 on a half cosine (diffusion_policy's schedule, no warm-up; recovery: constant).",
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


def _cost_rows(cfg: LeverStudyConfig, stages: dict[str, Stage], chosen: str, v2: str) -> list[str]:
    """v2's training path in CPU-core-hours (datasets included); validation SR against CPU-core-hours at the
    prior and along every online run from it (curve checkpoints charged their share of the run's CPU time);
    the whole recipe as run."""
    res = Path(cfg.results)
    path = ["heldout", f"data/{LEVERS[chosen][0]}", f"prior/{chosen}"] + ([v2] if v2 in ONLINE else [])
    facts = {n: _done(res, n) for n in path}
    if not all(facts.values()):
        return []
    prior = sum(facts[n]["core_minutes"] for n in path[:3])
    points = [(f"prior/{chosen}", prior, eval_records(res, f"prior/{chosen}", f"v2-prior-{chosen}"),
               v2 == f"prior/{chosen}")]
    for name in ONLINE:
        run = _done(res, name)
        for c in run.get("curve", []):
            points.append((f"{name} {c['name']} ({c['checkpoint']})",
                           prior + run["core_minutes"] * c["train_seconds"] / run["train_seconds"],
                           eval_records(res, name, f"v2-{name}-{c['name']}", "curve"), False))
        if run:
            points.append((f"{name} ({run.get('checkpoint', 'end')})", prior + run["core_minutes"],
                           eval_records(res, name, f"v2-{name}"), name == v2))
    for lever, (data, _) in ROUND2.items():  # the offline scale curve: priors on more data, more updates
        own = [_done(res, n) for n in ("heldout", f"data/{data}", f"prior/{lever}")]
        if all(own):
            points.append((f"prior/{lever}", sum(d["core_minutes"] for d in own),
                           eval_records(res, f"prior/{lever}", f"v2-prior-{lever}"), False))
    lines = ["", "## Training cost and SR against it", "",
             f"v2's path: {', '.join(f'`{n}`' for n in path)}; the online runs start from the prior; round 2's "
             "priors are trained from scratch on their own data. CPU time of every command, charged by the runner.",
             "",
             "| checkpoint | CPU-core-hours (datasets included) | validation SR [95 % CI] |", "|---|---|---|"]
    lines += [f"| {'**v2**: ' if mine else ''}{name} | {minutes / 60:.2f} | "
              f"{_ci(r) if r is not None else 'not evaluated yet'} |" for name, minutes, r, mine in points]
    total = sum(f["core_minutes"] for f in facts.values())
    every = sum(_done(res, n).get("core_minutes", 0.0) for n in stages)
    lines += ["", f"- v2's training path: {total / 60:.2f} CPU-core-hours; the whole recipe as run (every lever, "
              f"every online run, every evaluation, v1's benchmark evaluation included): {every / 60:.2f} "
              "CPU-core-hours"]
    return lines


def lever_report(cfg: LeverStudyConfig, stages: dict[str, Stage], rounds: tuple[str, ...] = ()) -> str:
    """Markdown: every lever's validation SR, its paired difference to ``base``, the choice, the online
    runs' curves and final validation SR, later rounds' sections (``rounds``: their markdown lines), v2
    against v1 on the benchmark; from committed records only."""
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
        lines += _cost_rows(cfg, stages, chosen, v2)
    lines += ["", "## Commands", "", "```"]
    for name in stages:
        lines += _done(res, name).get("commands", [])
    lines += ["```", ""]
    return "\n".join(lines)
