"""The cpu-small-v2 recipe's round 4: online imitation from the shipped priors, scored over their last checkpoints.

Round 1 continued its chosen prior (``recovery``) online and both runs scored below that prior's final
checkpoint on validation, which the snapshot protocol later showed to be a lucky one (58.5 % against 45.0 %
one checkpoint earlier). The cpu-small-v2 shipped when this round was defined was ``prior/recovery-4x`` (seed 0;
recovery-8x replaced it later), so the paper's method is tried again from it: ``ONLINE_PRIORS`` maps each run to the prior it continues, the dataset it replays and
its env flags beside the recovery lever's (the benchmark's robot and camera: round 1's ``online-fixed`` scored
+4.5 over the randomised embodiment). Everything else is round 1's online run (``navol.experiment.plan._online``:
DAgger, 16 envs, offline data replayed as half of every batch, ``online_iterations`` iterations), except that the
run keeps its last two checkpoints, 10 iterations apart.

The replayed dataset is ``recovery``, not the prior's own ``recovery-4x``: collected with the same seed and
schedule, its first 23 of 24 shards are byte-identical to the first 23 of recovery-4x's 94, so it is the first
quarter of the prior's data. A run replaying all of recovery-4x (12 GB resident) does not fit
beside another training run on this machine (the first attempt was killed by the kernel's OOM killer).

``online-8x-fixed`` is the same run from ``prior/recovery-8x`` (seed 0), the cpu-small-v2 shipped when it was
added (online-4x-fixed had shown no SR gain but 2.7 fewer colliding steps per episode, and the 8x path plus an
online phase still fits the issue's 6 CPU-core-hours). It replays ``recovery`` too, the first eighth of the
8x prior's data (recovery-8x was collected with the same seed and schedule): the same replay as
online-4x-fixed, small enough to run beside recovery-16x's 16 GB memory-mapped set.

An online run is scored like a snapshot lever (:mod:`navol.experiment.snapshots`): its final checkpoint and
the one before it on validation (``eval:<run>`` and ``eval:<run>/snapshot-1``), paired checkpoint by
checkpoint against its prior's final and snapshot checkpoints at the same training seed. The rule, fixed
before any run was evaluated (``online_candidate``): a run whose difference to its prior has an episode-level
95 % CI above 0 (the highest mean if several) is evaluated on all benchmark episodes (``eval:benchmark/<run>``)
beside cpu-small-v2's own benchmark records, paired.
"""

from __future__ import annotations

from pathlib import Path

from navol.bench.failures import FAILURE_CAUSES
from navol.experiment.lever_report import _collision_words, _done, _per_checkpoint
from navol.experiment.levers import FIXED, LeverStudyConfig, _policy_eval, prior_path
from navol.experiment.plan import Stage, _online, env_threads
from navol.experiment.report import eval_records
from navol.experiment.snapshots import checkpoint_names, checkpoint_pair, snapshot_stage
from navol.experiment.statistics import paired_estimate, words

__all__ = ["ONLINE_PRIORS", "build_online_stages", "online_candidate", "online_path", "online_rows"]

#: online run -> (the prior it continues, the dataset it replays, its env flags beside the recovery lever's)
ONLINE_PRIORS: dict[str, tuple[str, str, tuple[str, ...]]] = {"online-4x-fixed": ("recovery-4x", "recovery", FIXED),
                                                              "online-8x-fixed": ("recovery-8x", "recovery", FIXED)}


def online_path(run: str) -> list[str]:
    """The stages the online run is made by (what a policy exported from it cost): its prior's path, the
    replayed dataset and the run."""
    prior, replay, _ = ONLINE_PRIORS[run]
    return prior_path(prior) + [f"data/{replay}", run]


def build_online_stages(cfg: LeverStudyConfig, jobs: int = 1) -> dict[str, Stage]:
    """Each online run, its final and snapshot evaluations on validation, and the candidate's benchmark run."""
    work, res, out = Path(cfg.work), Path(cfg.results), {}
    threads = env_threads(jobs)
    exp = cfg.experiment(cfg.validation)
    for name, (prior, replay, flags) in ONLINE_PRIORS.items():
        step = _online(exp, str(res / f"prior/{prior}" / "checkpoint"), cfg.seed, work / name / "train", "replay",
                       work / "data" / replay, cfg.recovery_flags() + flags, threads, keep=2,
                       iterations=cfg.online_iterations)
        out[name] = Stage(name, "online", cfg.seed, (step,), needs=(f"prior/{prior}", f"data/{replay}"),
                          checkpoint_from="train", commit_checkpoint=True)
        ev = _policy_eval(cfg, name, name, cfg.validation, res / name / "checkpoint", f"v2-{name}", jobs)
        snap = snapshot_stage(cfg, name, f"v2-{name}", jobs)
        out[ev.name], out[snap.name] = ev, snap
    cand = online_candidate(cfg)
    if cand is not None:
        ev = _policy_eval(cfg, cand, f"benchmark/{cand}", cfg.benchmark, res / cand / "checkpoint",
                          f"cpu-small-v2-{cand}", jobs, trajectories=True)
        out[ev.name] = ev
    return out


def _differences(cfg: LeverStudyConfig) -> dict:
    """Each evaluated run's (records, its prior's records, run − prior paired over both checkpoints), by name;
    a run is left out until all four evaluations exist."""
    out = {}
    for name, (prior, _, _) in ONLINE_PRIORS.items():
        run, ref = checkpoint_pair(cfg, name, f"v2-{name}"), checkpoint_pair(cfg, f"prior/{prior}", f"v2-prior-{prior}")
        if run is not None and ref is not None:  # two checkpoints of one training seed
            out[name] = (list(run), list(ref), paired_estimate(list(ref), list(run), seeds=[cfg.seed, cfg.seed]))
    return out


def _candidate(diffs: dict) -> str | None:
    above = [n for n, (_, _, est) in diffs.items() if est.episodes[0] > 0]
    return max(above, key=lambda n: (diffs[n][2].mean, -list(ONLINE_PRIORS).index(n))) if above else None


def online_candidate(cfg: LeverStudyConfig) -> str | None:
    """The online run whose difference to its prior (both checkpoints) has an episode-level 95 % CI above 0,
    the highest mean if several; None if none has (or none is evaluated)."""
    return _candidate(_differences(cfg))


def online_rows(cfg: LeverStudyConfig) -> list[str]:
    """The round's markdown section: each run's two checkpoints against its prior's, and the candidate."""
    res = Path(cfg.results)
    lines = ["", "## Round 4: online imitation from the priors shipped (recovery-4x, then recovery-8x)", "",
             "Each run continues a prior online (round 1's online run: DAgger in 16 envs, the start of the prior's "
             f"data replayed, its first quarter for recovery-4x, eighth for recovery-8x; {cfg.online_iterations} iterations, the benchmark's robot and camera, the "
             "recovery lever's starts and labels); its final checkpoint and the one before it on validation, paired "
             "checkpoint by checkpoint with the prior's final and snapshot checkpoints.", "",
             "Each cell is written final / one before; failures are counted by cause "
             f"({' / '.join(FAILURE_CAUSES)}).", "",
             "| arm | checkpoints | validation SR | collisions / episode | failures | core-minutes |",
             "|---|---|---|---|---|---|"]
    diffs, notes = _differences(cfg), []
    for name, (prior, replay, _) in ONLINE_PRIORS.items():  # the table's rows, then each run's differences
        head, d = f"| {name} (from `prior/{prior}`, replaying `data/{replay}`) |", diffs.get(name)
        if d is None:
            lines.append(f"{head} – | not evaluated yet | – | – | – |")
            continue
        run, ref, est = d
        lines += [f"{head} {checkpoint_names(res, name)} | {_per_checkpoint(run)} | "
                  f"{_done(res, name).get('core_minutes', '–')} |",
                  f"| its prior `prior/{prior}` | {checkpoint_names(res, f'prior/{prior}')} | {_per_checkpoint(ref)} | – |"]
        coll = paired_estimate(ref, run, column="collisions", seeds=[cfg.seed, cfg.seed])
        notes += ["", "- over both checkpoints: " + words(name, f"prior/{prior}", est),
                  "- colliding steps per episode over both checkpoints: " + _collision_words(name, f"prior/{prior}", coll)]
    lines += notes
    cand = _candidate(diffs)
    lines += ["", "- the round's candidate (a difference to its prior with a CI above 0): "
              + (f"**{cand}**, its final checkpoint goes to the benchmark" if cand else "none")]
    if cand is not None:
        prior = ONLINE_PRIORS[cand][0]
        ref = eval_records(res, f"benchmark/v2-{prior}", f"cpu-small-v2-{prior}")
        got = eval_records(res, f"benchmark/{cand}", f"cpu-small-v2-{cand}")
        if ref is not None and got is not None:
            lines.append(f"- benchmark (all episodes, paired): "
                         f"{words(cand, 'cpu-small-v2', paired_estimate([ref], [got]))}")
    return lines
