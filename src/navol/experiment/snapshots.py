"""The cpu-small-v2 recipe's snapshot protocol: a prior scored over its last checkpoints and its training seeds.

One validation score of one checkpoint is a noisy measure of a recipe: recovery's checkpoint 132 optimiser
steps before its final one scored 13.5 points lower at training seed 0, and its four training seeds span
44.5–58.5 %. Levers a few points apart cannot be ranked on one checkpoint of one or two seeds. So for the
levers in ``SNAPSHOT_LEVERS``, at every training seed the recipe trains, the checkpoint ``SNAPSHOT`` before
the final one (the prior runs keep their last two: iter-003750 before iter-003882, 132 steps earlier; for
``recovery-4x`` iter-015500 before iter-015528) is
evaluated on validation as well (``eval:prior/<prior>/snapshot-1``, records in
``prior/<prior>/snapshot-1/eval``). An arm's score is the mean over its seeds of the mean over its final and
snapshot checkpoints; differences pair seed with seed and snapshot with snapshot on the same episodes, with
the episode-level interval over all pairs and the seed-level one over the seeds' means
(:mod:`navol.experiment.statistics`, ``seeds``).

How far one checkpoint's validation SR moves with the evaluation's own randomness alone (the sampler's
noise; every start is fixed) is measured beside it: ``NOISE_PRIORS``' final checkpoints evaluated again with
other sampling seeds (``navol bench eval --seed k``, ``eval:prior/<prior>/noise-<k>``).

The protocol's candidate for v2 (``snapshot_candidate``, a rule fixed before recovery-4x's second seed was
seen): the snapshot lever whose difference to recovery, over every seed both have (two or more) and both
checkpoints, has an episode-level 95 % CI above 0 (the highest mean if several); its seed-0 final checkpoint
(chosen by the rule, not by its score) is evaluated on all benchmark episodes beside cpu-small-v1.

The snapshot is copied from the prior's run directory (scratch, under the recipe's ``work``) when its
evaluation runs and removed once evaluated: the records are the artifact; the prior's committed training
command regenerates the checkpoint.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from navol.bench.records import ResultSet
from navol.experiment.lever_report import _benchmark_rows, _done, _path_minutes, _pct
from navol.experiment.levers import (SEEDS, LeverStudyConfig, _policy_eval, _with, benchmark_records,
                                     candidate_benchmark, prior_path)
from navol.experiment.plan import Stage
from navol.experiment.report import eval_records
from navol.experiment.statistics import SeedEstimate, arm_estimate, paired_estimate, words

__all__ = ["SNAPSHOT_LEVERS", "SNAPSHOT", "NOISE_PRIORS", "NOISE_SEEDS", "SCALE_RUNG", "snapshot_priors",
           "build_snapshot_stages", "snapshot_stage", "checkpoint_pair", "checkpoint_names",
           "snapshot_candidate", "snapshot_rows"]

#: the levers scored over their last checkpoints (the reference first)
SNAPSHOT_LEVERS = ("recovery", "base", "recovery-cosine", "recovery-4x", "recovery-8x", "recovery-4x-data",
                   "recovery-4x-steps", "recovery-16x", "recovery-lr1e-3", "recovery-4x-scenes160",
                   "recovery-4x-mem4", "recovery-4x-near4", "recovery-4x-critic4")
#: the checkpoint evaluated beside the final one: this many before it (the priors keep two checkpoints)
SNAPSHOT = 1
#: priors whose final checkpoint is evaluated again with other sampling seeds (the recipe's evaluations use 0)
NOISE_PRIORS = ("recovery",)
NOISE_SEEDS = (1, 2)
#: levers also compared with the scale they vary (recovery-4x for its variants, 4x and 8x for 16x), at one seed
#: or over every seed both have
SCALE_RUNG = {"recovery-8x": ("recovery-4x",), "recovery-4x-data": ("recovery-4x",),
              "recovery-4x-steps": ("recovery-4x",), "recovery-16x": ("recovery-4x", "recovery-8x"),
              "recovery-4x-scenes160": ("recovery-4x",), "recovery-4x-mem4": ("recovery-4x",),
              "recovery-4x-near4": ("recovery-4x",), "recovery-4x-critic4": ("recovery-4x",)}


def snapshot_priors(cfg: LeverStudyConfig, lever: str) -> dict[int, str]:
    """The prior stages (without ``prior/``) of ``lever`` by training seed: its own and its SEEDS entries'."""
    return {cfg.seed: lever, **{seed: name for name, (lv, seed) in SEEDS.items() if lv == lever}}


def build_snapshot_stages(cfg: LeverStudyConfig, jobs: int = 1) -> dict[str, Stage]:
    """``eval:prior/<prior>/snapshot-1`` for every prior of the snapshot levers, each after its prior."""
    res, out = Path(cfg.results), {}
    for lever in SNAPSHOT_LEVERS:
        for prior in snapshot_priors(cfg, lever).values():
            st = snapshot_stage(cfg, f"prior/{prior}", f"v2-prior-{prior}", jobs)
            out[st.name] = st
    for prior in NOISE_PRIORS:
        for k in NOISE_SEEDS:
            st = _policy_eval(cfg, f"prior/{prior}", f"prior/{prior}/noise-{k}", cfg.validation,
                              res / f"prior/{prior}" / "checkpoint", f"v2-prior-{prior}-noise-{k}", jobs, keep=False)
            out[st.name] = dataclasses.replace(st, steps=tuple(_with(step, ("--seed", str(k))) for step in st.steps))
    lever = snapshot_candidate(cfg)
    if lever is not None:
        st = candidate_benchmark(cfg, lever, jobs)
        out[st.name] = st
    return out


def _sets(cfg: LeverStudyConfig, lever: str) -> dict[int, tuple[ResultSet, ResultSet]]:
    """(final, snapshot) validation records of ``lever`` by training seed, where both are evaluated."""
    out = {seed: checkpoint_pair(cfg, f"prior/{prior}", f"v2-prior-{prior}")
           for seed, prior in snapshot_priors(cfg, lever).items()}
    return {seed: pair for seed, pair in out.items() if pair is not None}


def snapshot_stage(cfg: LeverStudyConfig, stage: str, label: str, jobs: int = 1) -> Stage:
    """``eval:<stage>/snapshot-1``: the checkpoint SNAPSHOT before training stage ``stage``'s final one on
    validation (records ``<label>-snapshot-1``), copied from its run directory, not kept once evaluated."""
    name = f"{stage}/snapshot-{SNAPSHOT}"
    st = _policy_eval(cfg, stage, name, cfg.validation, Path(cfg.results) / name / "checkpoint",
                      f"{label}-snapshot-{SNAPSHOT}", jobs, keep=False)
    return dataclasses.replace(st, snapshot=SNAPSHOT)


def checkpoint_pair(cfg: LeverStudyConfig, stage: str, label: str) -> tuple[ResultSet, ResultSet] | None:
    """(final, snapshot) validation records of training stage ``stage`` (records ``label``), None unless both
    are evaluated."""
    res = Path(cfg.results)
    final = eval_records(res, stage, label)
    snap = eval_records(res, f"{stage}/snapshot-{SNAPSHOT}", f"{label}-snapshot-{SNAPSHOT}")
    return None if final is None or snap is None else (final, snap)


def checkpoint_names(res: Path, stage: str) -> str:
    """Training stage ``stage``'s final checkpoint and the snapshot evaluated before it, written final / one
    before (from their DONE markers; '' before either is done)."""
    names = (_done(res, stage).get("checkpoint"), _done(res, f"eval:{stage}/snapshot-{SNAPSHOT}").get("snapshot"))
    return " / ".join(n for n in names if n)


def _checkpoints(cfg: LeverStudyConfig, lever: str) -> str:
    """The checkpoints a lever's score reads (the snapshot's and the final one's names), from its first seed's
    DONE markers."""
    stage = f"prior/{snapshot_priors(cfg, lever)[cfg.seed]}"
    names = [_done(Path(cfg.results), f"eval:{stage}/snapshot-{SNAPSHOT}").get("snapshot"),
             _done(Path(cfg.results), stage).get("checkpoint")]
    return ", ".join(n for n in names if n) or "–"


def _flat(pairs: dict[int, tuple[ResultSet, ResultSet]], seeds: list[int]) -> tuple[list[ResultSet], list[int]]:
    return [r for s in seeds for r in pairs[s]], [s for s in seeds for _ in pairs[s]]


def _differences(sets: dict[str, dict[int, tuple[ResultSet, ResultSet]]]
                 ) -> dict[str, tuple[list[int], SeedEstimate]]:
    """Each snapshot lever's difference to the reference over the seeds both have (two or more) and both
    checkpoints, with those seeds (``sets``: every lever's :func:`_sets`)."""
    ref, out = SNAPSHOT_LEVERS[0], {}
    for lever in SNAPSHOT_LEVERS[1:]:
        common = sorted(set(sets[ref]) & set(sets[lever]))
        if len(common) >= 2:
            (a, seeds), (b, _) = _flat(sets[ref], common), _flat(sets[lever], common)
            out[lever] = (common, paired_estimate(a, b, seeds=seeds))
    return out


def _candidate(diffs: dict[str, tuple[list[int], SeedEstimate]]) -> str | None:
    above = [lv for lv, (_, est) in diffs.items() if est.episodes[0] > 0]
    return max(above, key=lambda lv: (diffs[lv][1].mean, -SNAPSHOT_LEVERS.index(lv))) if above else None


def snapshot_candidate(cfg: LeverStudyConfig) -> str | None:
    """The protocol's v2 candidate: the snapshot lever whose difference to recovery (seeds both have, both
    checkpoints) has an episode-level 95 % CI above 0, the highest mean if several; None if none has."""
    return _candidate(_differences({lv: _sets(cfg, lv) for lv in SNAPSHOT_LEVERS}))


def snapshot_rows(cfg: LeverStudyConfig) -> list[str]:
    """The protocol's markdown section: each lever's final and snapshot SR by seed, its score, and its
    difference to the reference (the first of ``SNAPSHOT_LEVERS``) over the seeds both have."""
    sets = {lv: _sets(cfg, lv) for lv in SNAPSHOT_LEVERS}
    lines = ["", "## Scored over the last two checkpoints and every training seed", "",
             "Each prior's final checkpoint and the one written before it (the runs checkpoint every 250 steps and "
             "at their end; the table names both) on validation, at every training seed; a lever's score is the "
             "mean over seeds of the two checkpoints' mean. Differences pair seed with seed and checkpoint with "
             "checkpoint; the bracket is the episode-level 95 % CI, then the one over training seeds.", "",
             "| lever | checkpoints | validation SR by seed: final / one before (seed) | score [95 % CI, episodes] | "
             "seeds |", "|---|---|---|---|---|"]
    for lever in SNAPSHOT_LEVERS:
        pairs = sets[lever]
        if not pairs:
            lines.append(f"| {lever} | – | not evaluated yet | – | – |")
            continue
        by_seed = "; ".join(f"{_pct(arm_estimate([f]).mean)} / {_pct(arm_estimate([s]).mean)} ({k})"
                            for k, (f, s) in sorted(pairs.items()))
        flat, seeds = _flat(pairs, sorted(pairs))
        est = arm_estimate(flat, seeds=seeds)
        lines.append(f"| {lever} | {_checkpoints(cfg, lever)} | {by_seed} | {_pct(est.mean)} [{_pct(est.episodes[0])}, "
                     f"{_pct(est.episodes[1])}] | {len(pairs)} |")
    lines += _noise_rows(cfg)
    diffs = _differences(sets)
    for lever, (common, est) in diffs.items():
        lines += ["", f"- over seeds {', '.join(map(str, common))} and both checkpoints: "
                  + words(lever, SNAPSHOT_LEVERS[0], est)]
        lines += _rung_rows(sets, lever)
    lines += _one_seed_rows(sets, diffs)
    cand = _candidate(diffs)
    lines += ["", f"- the protocol's candidate (a difference to recovery with a CI above 0): "
                  f"{f'**{cand}**, its seed-0 final checkpoint goes to the benchmark' if cand else 'none'}"]
    v1, v2 = benchmark_records(cfg)[0], eval_records(Path(cfg.results), f"benchmark/v2-{cand}", f"cpu-small-v2-{cand}")
    if cand and v1 is not None and v2 is not None:
        lines += _benchmark_rows(v1, v2, f"The snapshot protocol's candidate (`prior/{cand}`, seed 0, final)")
        lines += _against_earlier(cfg, cand, v2)
        path = prior_path(cand)
        minutes = _path_minutes(Path(cfg.results), path)
        if minutes is not None:
            lines += [f"- its training path ({', '.join(f'`{n}`' for n in path)}): {minutes / 60:.2f} "
                      "CPU-core-hours, datasets included"]
    return lines


def _rung_rows(sets: dict[str, dict[int, tuple[ResultSet, ResultSet]]], lever: str) -> list[str]:
    """A scale lever against each SCALE_RUNG it varies, over the seeds both have (two or more) and both
    checkpoints; the candidate rule still reads only the difference to the reference."""
    lines = []
    for other in SCALE_RUNG.get(lever, ()):
        common = sorted(set(sets[other]) & set(sets[lever]))
        if len(common) >= 2:
            (a, seeds), (b, _) = _flat(sets[other], common), _flat(sets[lever], common)
            lines.append(f"- over seeds {', '.join(map(str, common))} and both checkpoints: "
                         + words(lever, other, paired_estimate(a, b, seeds=seeds)))
    return lines


def _one_seed_rows(sets: dict[str, dict[int, tuple[ResultSet, ResultSet]]], diffs: dict) -> list[str]:
    """Levers evaluated at only one seed that the reference also has: their difference there (both checkpoints),
    against the reference and against their SCALE_RUNG; not a candidate (the rule needs two seeds)."""
    lines, ref = [], SNAPSHOT_LEVERS[0]
    for lever in SNAPSHOT_LEVERS[1:]:
        common = sorted(set(sets[ref]) & set(sets[lever]))
        if lever in diffs or len(common) != 1:
            continue
        seed = common[0]
        others = [ref] + [x for x in SCALE_RUNG.get(lever, ()) if seed in sets[x]]
        for other in others:
            est = paired_estimate(list(sets[other][seed]), list(sets[lever][seed]), seeds=[seed, seed])
            lines += [f"- at seed {seed} only, both checkpoints (one seed: not a candidate yet): "
                      + words(lever, other, est)]
    return [""] + lines if lines else []


def _against_earlier(cfg: LeverStudyConfig, cand: str, v2: ResultSet) -> list[str]:
    """The candidate against every other snapshot lever evaluated on the benchmark before it (an earlier
    candidate, perhaps the shipped policy), paired on the same episodes."""
    lines = []
    for lever in SNAPSHOT_LEVERS:
        old = eval_records(Path(cfg.results), f"benchmark/v2-{lever}", f"cpu-small-v2-{lever}")
        if lever != cand and old is not None:
            lines.append("- on the benchmark, against an earlier candidate: "
                         + words(cand, lever, paired_estimate([old], [v2])))
    return lines


def _noise_rows(cfg: LeverStudyConfig) -> list[str]:
    """Each NOISE_PRIORS checkpoint's SR under every sampling seed evaluated, and each against seed 0's."""
    res, lines = Path(cfg.results), []
    for prior in NOISE_PRIORS:
        ref = eval_records(res, f"prior/{prior}", f"v2-prior-{prior}")
        runs = {k: eval_records(res, f"prior/{prior}/noise-{k}", f"v2-prior-{prior}-noise-{k}") for k in NOISE_SEEDS}
        runs = {k: r for k, r in runs.items() if r is not None}
        if ref is None or not runs:
            continue
        srs = ", ".join(f"{_pct(arm_estimate([r]).mean)} (seed {k})" for k, r in [(0, ref), *runs.items()])
        lines += ["", f"- `prior/{prior}`'s final checkpoint with other sampling noise (the same starts; "
                      f"`navol bench eval --seed k`): {srs}"]
        lines += ["  - " + words(f"sampling seed {k}", "seed 0", paired_estimate([ref], [r])) for k, r in runs.items()]
    return lines
