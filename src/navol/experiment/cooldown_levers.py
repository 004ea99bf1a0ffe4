"""The cpu-small-v2 recipe's round 5: the shipped prior's learning rate annealed to 0 after its training.

Every prior of the recipe trains at a constant rate (5e-4) and is saved at its last update. A constant rate
takes full steps to the end, so neighbouring checkpoints of one run score apart: recovery's final checkpoint
and the one 132 steps before it scored 58.5 and 45.0 % at training seed 0, recovery-8x's 65.0 / 62.0 and
62.5 / 63.0 at seeds 0 and 1. Round 2's ``recovery-cosine`` annealed the rate over the whole run and scored
lower at recovery's scale (the rate halved early, when the prior was far from fitted); this round anneals only
after the run. Each arm continues a prior of ``recovery-8x`` (the one shipped when the round was defined, at
each training seed the recipe trained it) from its committed final weights (``navol train offline --init``,
a fresh AdamW state) for a tenth of its updates, the rate on a half cosine from 5e-4 to 0 over those updates
(``anneal-8x``, ``--lr-schedule cosine``). A control arm at the constant rate (the same updates, to take apart
what the annealing adds from what more updates and the optimiser's restart do) was defined beside it and
dropped, unrun, once ``anneal-8x`` showed no gain at training seed 0: only a gain needs taking apart.

The runs read ``data/recovery-4x``: the collection command of recovery-8x's data with half its steps (the
same seed and scene schedule), so samples the prior was trained on; recovery-8x's own set (11 GB resident)
does not fit beside another training run on this machine. The data order follows the prior's training seed.

An arm is scored like a snapshot lever (:mod:`navol.experiment.snapshots`): its final checkpoint and the one
before it on validation, paired seed with seed and checkpoint with checkpoint against the prior's final and
snapshot checkpoints. The rule, fixed before any arm was trained (``cooldown_candidate``): an arm whose
difference to the prior over both seeds and both checkpoints has an episode-level 95 % CI above 0 (the
highest mean if several) is evaluated at its seed-0 final checkpoint on all benchmark episodes
(``eval:benchmark/<arm>``), beside cpu-small-v2's own benchmark records, paired.
"""

from __future__ import annotations

from pathlib import Path

from navol.bench.failures import FAILURE_CAUSES
from navol.bench.records import ResultSet
from navol.experiment.lever_report import _collision_words, _done, _per_checkpoint
from navol.experiment.levers import LeverStudyConfig, _lever_spec, _policy_eval, _with, prior_path
from navol.experiment.plan import Stage, _offline
from navol.experiment.report import eval_records
from navol.experiment.snapshots import checkpoint_names, checkpoint_pair, snapshot_priors, snapshot_stage
from navol.experiment.statistics import SeedEstimate, paired_estimate, words

__all__ = ["COOLDOWNS", "COOLDOWN_DATA", "COOLDOWN_FRACTION", "cooldown_runs", "cooldown_steps",
           "cooldown_path", "build_cooldown_stages", "cooldown_candidate", "cooldown_rows"]

#: arm -> (the lever whose priors it continues, the learning-rate schedule of the continuation)
COOLDOWNS: dict[str, tuple[str, str]] = {"anneal-8x": ("recovery-8x", "cosine")}
#: the dataset the continuations read (the first half of recovery-8x's collection)
COOLDOWN_DATA = "recovery-4x"
#: a continuation's updates as a share of its prior's
COOLDOWN_FRACTION = 0.1


def cooldown_runs(cfg: LeverStudyConfig, arm: str) -> dict[int, tuple[str, str]]:
    """An arm's runs by training seed: (its stage ``cooldown/<arm>[-seed<k>]``, the prior stage it continues)."""
    lever = COOLDOWNS[arm][0]
    return {seed: (f"cooldown/{arm}" + ("" if seed == cfg.seed else f"-seed{seed}"), f"prior/{prior}")
            for seed, prior in snapshot_priors(cfg, lever).items()}


def cooldown_steps(cfg: LeverStudyConfig, arm: str) -> int:
    """Optimiser steps of an arm's continuation: COOLDOWN_FRACTION of its prior's, rounded up."""
    _, _, scale = _lever_spec(COOLDOWNS[arm][0])
    return -(-cfg.prior_steps * scale // round(1 / COOLDOWN_FRACTION))


def cooldown_path(arm: str) -> list[str]:
    """The stages the arm's seed-0 run is made by (what a policy exported from it cost)."""
    return prior_path(COOLDOWNS[arm][0]) + [f"data/{COOLDOWN_DATA}", f"cooldown/{arm}"]


def build_cooldown_stages(cfg: LeverStudyConfig, jobs: int = 1) -> dict[str, Stage]:
    """Each arm's runs with their final and snapshot evaluations on validation, and the candidate's benchmark run."""
    work, res, out = Path(cfg.work), Path(cfg.results), {}
    exp = cfg.experiment(cfg.validation)
    for arm, (_, schedule) in COOLDOWNS.items():
        for seed, (name, prior) in cooldown_runs(cfg, arm).items():
            train = _with(_offline(exp, work / "data" / COOLDOWN_DATA, str(res / prior / "checkpoint"), seed,
                                   work / name / "train", None, steps=cooldown_steps(cfg, arm)),
                          ("--lr-schedule", schedule))
            out[name] = Stage(name, "cooldown", seed, (train,), needs=(prior, f"data/{COOLDOWN_DATA}", "heldout"),
                              checkpoint_from="train")
            label = f"v2-{name.replace('/', '-')}"
            ev = _policy_eval(cfg, name, name, cfg.validation, res / name / "checkpoint", label, jobs,
                              keep=seed == cfg.seed)
            snap = snapshot_stage(cfg, name, label, jobs)
            out[ev.name], out[snap.name] = ev, snap
    cand = cooldown_candidate(cfg)
    if cand is not None:
        name = cooldown_runs(cfg, cand)[cfg.seed][0]
        ev = _policy_eval(cfg, name, f"benchmark/{cand}", cfg.benchmark, res / name / "checkpoint",
                          f"cpu-small-v2-{cand}", jobs, trajectories=True)
        out[ev.name] = ev
    return out


def _pairs(cfg: LeverStudyConfig, arm: str) -> dict[int, tuple[tuple[ResultSet, ResultSet], tuple[ResultSet, ResultSet]]]:
    """(the run's (final, snapshot), its prior's (final, snapshot)) validation records by seed, where all four
    are evaluated."""
    out = {}
    for seed, (name, prior) in cooldown_runs(cfg, arm).items():
        run = checkpoint_pair(cfg, name, f"v2-{name.replace('/', '-')}")
        ref = checkpoint_pair(cfg, prior, f"v2-{prior.replace('/', '-')}")
        if run is not None and ref is not None:
            out[seed] = (run, ref)
    return out


def _complete(cfg: LeverStudyConfig, arm: str) -> dict | None:
    """An arm's pairs once every seed is evaluated, else None."""
    pairs = _pairs(cfg, arm)
    return pairs if len(pairs) == len(cooldown_runs(cfg, arm)) else None


def _estimate(pairs: dict, column: str = "success") -> SeedEstimate:
    """Run − prior in ``column`` over every seed and both checkpoints, seed with seed and checkpoint with
    checkpoint."""
    seeds = sorted(pairs)
    a = [r for s in seeds for r in pairs[s][1]]
    b = [r for s in seeds for r in pairs[s][0]]
    return paired_estimate(a, b, column=column, seeds=[s for s in seeds for _ in range(2)])


def _candidate(cfg: LeverStudyConfig) -> tuple[str | None, dict[str, SeedEstimate]]:
    diffs = {arm: _estimate(p) for arm in COOLDOWNS if (p := _complete(cfg, arm)) is not None}
    above = [arm for arm, est in diffs.items() if est.episodes[0] > 0]
    best = max(above, key=lambda a: (diffs[a].mean, -list(COOLDOWNS).index(a))) if above else None
    return best, diffs


def cooldown_candidate(cfg: LeverStudyConfig) -> str | None:
    """The arm whose difference to its prior over every seed and both checkpoints has an episode-level 95 % CI
    above 0 (the highest mean if several); None if none has, or while an arm's seeds are not all evaluated."""
    return _candidate(cfg)[0]


def cooldown_rows(cfg: LeverStudyConfig) -> list[str]:
    """The round's markdown section: every run's two checkpoints beside its prior's, the differences, the
    candidate."""
    res = Path(cfg.results)
    lines = ["", "## Round 5: the shipped prior continued for a tenth of its updates, the rate annealed to 0", "",
             "Each arm continues recovery-8x's prior at each training seed from its final weights (a fresh optimiser) "
             f"on `data/{COOLDOWN_DATA}` (the first half of its collection), the rate on a half cosine from 5e-4 to 0 "
             "(`anneal-8x`). Each cell is written final / one before; "
             f"failures are counted by cause ({' / '.join(FAILURE_CAUSES)}).", "",
             "| run | seed | updates | checkpoints | validation SR | collisions / episode | failures | core-minutes |",
             "|---|---|---|---|---|---|---|---|"]
    runs = {arm: cooldown_runs(cfg, arm) for arm in COOLDOWNS}
    pairs = {arm: _pairs(cfg, arm) for arm in COOLDOWNS}
    first = next(iter(COOLDOWNS))
    for seed, (_, prior) in runs[first].items():  # every arm continues the same priors
        ref = checkpoint_pair(cfg, prior, f"v2-{prior.replace('/', '-')}")
        cells = _per_checkpoint(ref) if ref is not None else "not evaluated yet | – | –"
        updates = cfg.prior_steps * _lever_spec(COOLDOWNS[first][0])[2]
        lines.append(f"| `{prior}` (the prior) | {seed} | {updates} | {checkpoint_names(res, prior) or '–'} | {cells} | "
                     f"{_done(res, prior).get('core_minutes', '–')} |")
        for arm in COOLDOWNS:
            name = runs[arm][seed][0]
            cells = _per_checkpoint(pairs[arm][seed][0]) if seed in pairs[arm] else "not evaluated yet | – | –"
            lines.append(f"| `{name}` | {seed} | {cooldown_steps(cfg, arm)} | {checkpoint_names(res, name) or '–'} | {cells} | "
                         f"{_done(res, name).get('core_minutes', '–')} |")
    cand, diffs = _candidate(cfg)
    lines.append("")
    for arm, est in diffs.items():
        coll = _estimate(_complete(cfg, arm), "collisions")
        lines += [f"- over every seed and both checkpoints: {words(arm, 'prior', est)}",
                  "- colliding steps per episode over every seed and both checkpoints: "
                  + _collision_words(arm, "prior", coll)]
    lines.append("- the round's candidate (a difference to the prior with a CI above 0): "
                 + (f"**{cand}**, its seed-0 final checkpoint goes to the benchmark" if cand else "none"))
    if cand is not None:
        ref = eval_records(res, "benchmark/v2-recovery-8x", "cpu-small-v2-recovery-8x")
        got = eval_records(res, f"benchmark/{cand}", f"cpu-small-v2-{cand}")
        if ref is not None and got is not None:
            lines.append(f"- benchmark (all episodes, paired): {words(cand, 'cpu-small-v2', paired_estimate([ref], [got]))}")
    return lines
