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
(its data collected in the benchmark's robot and camera), ``recovery-2x``, ``recovery-4x`` and ``recovery-8x``
(twice, four and eight times the data and the updates: scale), ``recovery-4x-data`` and
``recovery-4x-steps`` (scale taken apart: recovery-4x's data with recovery's updates, recovery's data with
recovery-4x's updates), ``recovery-contact50`` (half the episodes start in contact, not a quarter),
``recovery-dart90`` (DART heading noise up to 90°, not 45°: more states off the expert's path), ``recovery-mem4`` (recovery's data, the policy seeing 4 RGB frames 7 control steps = 1.05 s apart,
not the current frame only), ``recovery-patch8`` (recovery's data, RGB and depth tokens of 8 px: 8 × 8 per
image, not 4 × 4), ``recovery-ctg`` (recovery's samples with the expert's cost-to-go probes,
:mod:`navol.nav.cost_to_go`, which the policy also learns to predict from its visual and goal tokens) and
``recovery-ema`` (recovery's data and updates, the prior saved as the running average of its weights,
:mod:`navol.train.weight_average`) and ``recovery-cosine`` (recovery's data and updates, the learning
rate annealed to 0 on a half cosine, :mod:`navol.train.lr_schedule`, not constant), ``recovery-4x-mem4``
(recovery-mem4's frame memory on recovery-4x's data and updates: on held-out states that start pressed against
a wall the image is often a blank wall and every prior's first metre is no better than a blind line to the goal,
while a robot that drove into the wall has seen the way it came), ``recovery-4x-near4`` (recovery-4x's data
and updates, samples with an obstacle within 0.5 m ahead drawn four times as often: 3.7 % of recovery's
samples, :mod:`navol.train.sample_weights`), ``recovery-4x-critic4`` (recovery-4x's data and updates, the
critic trained on every 4th update only at 4 times its weight: skipping its forward and backward passes
makes the other updates about a quarter cheaper, so if the policy is no worse, a scale rung costs less) —
these train the prior otherwise
(``PRIOR_FLAGS``); none changes
round 1's choice or its online runs.
``SEEDS`` trains some priors again with another training seed on the same data; where a round-2 lever
has both seeds it is compared with recovery over both.

Stages run on :class:`navol.experiment.runner.StageRunner` (resumable, the CPU time of every command charged);
``benchmarks/recipe_cpu_small_v2.py`` is the command line, :mod:`navol.experiment.lever_report` the report.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from navol.bench.records import ResultSet
from navol.config import check_range
from navol.experiment.plan import (EVAL_INFERENCE, TARGET_POOL, ExperimentConfig, Stage, Step, _collect, _eval,
                                   _merge, _offline, _online, env_threads, heldout_stage)
from navol.experiment.report import eval_records
from navol.experiment.statistics import arm_estimate, paired_estimate

__all__ = ["LeverStudyConfig", "LEVERS", "ONLINE", "ROUND2", "PRIOR_FLAGS", "SEEDS", "FIXED", "build_lever_stages",
           "choose_lever", "choose_v2", "chosen_lever", "chosen_v2", "round2_candidate", "benchmark_records",
           "candidate_benchmark", "prior_path", "DATA_SCALE",
           "V1_CHECKPOINT"]

#: lever -> (dataset, auxiliary clearance-ray loss)
LEVERS: dict[str, tuple[str, bool]] = {"base": ("base", False), "recovery": ("recovery", False),
                                       "rays": ("base", True), "recovery-rays": ("recovery", True)}
#: the benchmark's embodiment (navol-procedural-v1's manifest: agent radius 0.25 m, camera 0.3 m high,
#: pitch 0 deg, which the env's defaults are) instead of the training envs' randomised robot and camera
FIXED = ("--env.randomize.agent-size", "false", "--env.randomize.camera-height", "false",
         "--env.randomize.camera-pitch", "false")
#: online run -> its env flags beside the chosen lever's
ONLINE: dict[str, tuple[str, ...]] = {"online": (), "online-fixed": FIXED}
#: round 2, variants of round 1's choice (recovery) measured against it: lever -> (dataset, prior updates as a
#: multiple of round 1's)
ROUND2: dict[str, tuple[str, int]] = {"recovery-fixed": ("recovery-fixed", 1), "recovery-2x": ("recovery-2x", 2),
                                       "recovery-4x": ("recovery-4x", 4),
                                       "recovery-contact50": ("recovery-contact50", 1),
                                       "recovery-dart90": ("recovery-dart90", 1),
                                       "recovery-mem4": ("recovery", 1), "recovery-patch8": ("recovery", 1),
                                       "recovery-ctg": ("recovery-ctg", 1), "recovery-ema": ("recovery", 1),
                                       "recovery-cosine": ("recovery", 1), "recovery-8x": ("recovery-8x", 8),
                                       "recovery-4x-data": ("recovery-4x", 1), "recovery-4x-steps": ("recovery", 4),
                                       "recovery-16x": ("recovery-16x", 16), "recovery-lr1e-3": ("recovery", 1),
                                       "recovery-4x-scenes160": ("recovery-4x-scenes160", 4),
                                       "recovery-4x-mem4": ("recovery-4x", 4), "recovery-4x-near4": ("recovery-4x", 4),
                                       "recovery-4x-critic4": ("recovery-4x", 4)}
#: datasets larger than round 1's: dataset -> its collection steps as a multiple of round 1's
DATA_SCALE: dict[str, int] = {"recovery-2x": 2, "recovery-4x": 4, "recovery-8x": 8, "recovery-16x": 16,
                              "recovery-4x-scenes160": 4}
#: training scenes of recovery-4x-scenes160's data (every other dataset: LeverStudyConfig's scene pool, 40)
MANY_SCENES = 160
#: datasets stored with half-precision depth (16x at float32 would not fit the machine's memory twice):
#: dataset -> its extra collection flags; the priors trained on them read their images memory-mapped, so that
#: two training seeds share one copy in the page cache
HALF_DEPTH: dict[str, tuple[str, ...]] = {"recovery-16x": ("--depth-dtype", "float16")}
MAPPED = ("--data-mmap", "true")
#: round-2 levers whose prior trains otherwise (a memory, a token grid, an auxiliary head, a weight average):
#: lever -> its extra offline-training flags
#: a strided frame memory: 4 RGB frames 7 control steps (1.05 s) apart, oldest first
MEM4 = ("--memory-size", "4", "--memory-stride", "7")
PRIOR_FLAGS: dict[str, tuple[str, ...]] = {"recovery-mem4": MEM4, "recovery-4x-mem4": MEM4,
                                           "recovery-4x-near4": ("--near-weight", "4"),
                                           "recovery-patch8": ("--patch", "8"), "recovery-ctg": ("--aux-ctg", "true"),
                                           "recovery-ema": ("--ema-power", "0.75"),
                                           "recovery-cosine": ("--lr-schedule", "cosine"), "recovery-16x": MAPPED,
                                           "recovery-lr1e-3": ("--lr", "1e-3"),
                                           "recovery-4x-critic4": ("--critic-every", "4")}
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
                                     "recovery-cosine-seed3": ("recovery-cosine", 3),
                                     "recovery-4x-seed1": ("recovery-4x", 1), "recovery-4x-seed2": ("recovery-4x", 2),
                                     "recovery-4x-data-seed1": ("recovery-4x-data", 1),
                                     "recovery-4x-steps-seed1": ("recovery-4x-steps", 1),
                                     "recovery-8x-seed1": ("recovery-8x", 1), "recovery-16x-seed1": ("recovery-16x", 1),
                                     "recovery-lr1e-3-seed1": ("recovery-lr1e-3", 1),
                                     "recovery-4x-scenes160-seed1": ("recovery-4x-scenes160", 1),
                                     "recovery-4x-mem4-seed1": ("recovery-4x-mem4", 1),
                                     "recovery-4x-near4-seed1": ("recovery-4x-near4", 1),
                                     "recovery-4x-critic4-seed1": ("recovery-4x-critic4", 1)}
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
                 "recovery-8x": self.recovery_flags(), "recovery-16x": self.recovery_flags() + HALF_DEPTH["recovery-16x"],
                 "recovery-4x-scenes160": self.recovery_flags() + ("--scenes.num-scenes", str(MANY_SCENES)),
                 "recovery-contact50": self.recovery_flags(self.contact_prob_high),
                 "recovery-dart90": self.recovery_flags() + ("--noise.max-deg", f"{self.dart_deg_high:g}"),
                 "recovery-ctg": self.recovery_flags() + ("--ctg.num-bearings", str(self.ctg_bearings))}[name]
        return flags, self.data_steps * DATA_SCALE.get(name, 1)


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


def prior_path(lever: str) -> list[str]:
    """The stages a lever's prior is made by: the held-out set, its dataset, the prior (a SEEDS entry: its lever's
    dataset)."""
    return ["heldout", f"data/{_lever_spec(lever)[0]}", f"prior/{lever}"]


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


def candidate_benchmark(cfg: LeverStudyConfig, lever: str, jobs: int = 1) -> Stage:
    """``eval:benchmark/v2-<lever>``: a candidate's seed-0 prior on all benchmark episodes (paths kept)."""
    return _policy_eval(cfg, f"prior/{lever}", f"benchmark/v2-{lever}", cfg.benchmark,
                        Path(cfg.results) / f"prior/{lever}" / "checkpoint", f"cpu-small-v2-{lever}", jobs,
                        trajectories=True)


def build_lever_stages(cfg: LeverStudyConfig, chosen: str | None, jobs: int = 1,
                       v2: str | None = None, r2: str | None = None) -> dict[str, Stage]:
    """Every stage of the recipe by name; the online runs and their evaluations exist once ``chosen`` (the
    lever picked on validation, :func:`choose_lever`) is known, v2's benchmark evaluation once ``v2`` (the
    stage whose checkpoint is v2, picked on validation, :func:`choose_v2`) is; v1's benchmark evaluation
    always; round 2's candidate's (``r2``, :func:`round2_candidate`) once it is known."""
    work, res = Path(cfg.work), Path(cfg.results)
    threads = env_threads(jobs)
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
        ev = candidate_benchmark(cfg, r2, jobs)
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
