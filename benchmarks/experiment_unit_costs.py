"""What S's work budget is: the unit costs of the experiment's training commands, measured side by side.

`navol reproduce` budgets its arms in work (updates), so that a seed repeats the work of the others
on any machine (a CPU-minute bought 3-6x more work on one sitting's machine than on another's).
S, online imitation from scratch, has "the compute of O + N": its iterations must cost what O's
pretraining steps and the main N's iterations cost. Those are different commands, so this script
measures their CPU time on one machine, in one sitting, two at a time (one core each, as the
experiment runs them):

- offline steps (O's pretraining; B's fine-tuning command, the same network and batch): runs of
  ``n1`` and ``n2`` steps;
- the main N's iterations (N-replay from O, frozen encoder, O's data replayed): runs of ``n1`` and
  ``n2`` iterations;
- S's iterations (from scratch, encoder trained, the paper's rule): runs of ``n1`` and ``n2``
  iterations;
- O's data collection (48,000 DART samples), once.

A run's CPU time is ``startup + n x unit`` (startup: imports, scenes, N's token cache); two lengths
give both. S then gets the iterations whose CPU time matches O's and N's:

    S_iterations = (collect_O + cpu_offline(prior_steps) + cpu_N(replay_iterations) - startup_S) / unit_S

with ``cpu_X(n) = startup_X + n x unit_X``. Usage (datasets from `navol reproduce`: O's and B's of
``--seed``, and the held-out set)::

    python benchmarks/experiment_unit_costs.py --seed 2 --jobs 2

writes ``results/reproduce/unit_costs.json``; ``navol.experiment.plan.S_ITERATIONS`` is its
``s_iterations``.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from navol.experiment.plan import ExperimentConfig, _merge, build_stages, stage_name
from navol.experiment.runner import run_command
from navol.experiment.unit_costs import s_iterations, unit_costs

logger = logging.getLogger("experiment_unit_costs")


def _probe_argv(argv: tuple[str, ...], flag: str, n: int, run: Path) -> list[str]:
    """``argv`` made to run ``n`` updates into run directory ``run`` (``flag``: --steps or --iterations)."""
    return list(_merge(argv, (flag, str(n), "--run-root", str(run.parent), "--run-name", run.name)))


def _probes(cfg: ExperimentConfig, seed: int, scratch: Path, lengths: dict[str, tuple[int, int]]) -> list[tuple]:
    """(kind, n, argv, output directory) of every probe run."""
    stages = build_stages(cfg, "replay", jobs=2)
    steps = {arm: {s.name: s for s in stages[stage_name(arm, seed)].steps} for arm in ("O", "B", "N-replay", "S")}
    train = {arm: steps[arm]["train"] for arm in ("B", "N-replay", "S")}
    for stage, step in ((stage_name("O", seed), steps["O"]["data"]), (stage_name("B", seed), steps["B"]["data"]),
                        ("heldout", stages["heldout"].steps[0])):
        if not (Path(step.out) / "manifest.json").is_file():
            raise SystemExit(f"{step.out}: missing; `navol reproduce --stage {stage} --print` shows its command")
    collect = scratch / "collect-1"
    out = [("collect", 1, list(_merge(steps["O"]["data"].argv, ("--out", str(collect)))), collect)]
    for kind, flag, arm in (("offline", "--steps", "B"), ("N", "--iterations", "N-replay"), ("S", "--iterations", "S")):
        for n in lengths[kind]:
            run = scratch / f"{kind}-{n}"
            out.append((kind, n, _probe_argv(train[arm].argv, flag, n, run), run))
    return out


def _run(probe: tuple, scratch: Path) -> dict:
    kind, n, argv, run = probe
    if run.exists():
        shutil.rmtree(run)
    log = scratch / f"{kind}-{n}.log"
    logger.info("probe %s n=%d: navol %s", kind, n, " ".join(argv))
    rc, wall, cpu = run_command(argv, log)
    if rc != 0:
        raise SystemExit(f"probe {kind} n={n} failed (exit {rc}); see {log}")
    logger.info("probe %s n=%d: %.1f CPU-s (%.1f wall-s)", kind, n, cpu, wall)
    return {"kind": kind, "n": n, "cpu_s": round(cpu, 2), "wall_s": round(wall, 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=2, help="whose O prior and datasets the probes use")
    ap.add_argument("--jobs", type=int, default=2, help="probes side by side (one core each)")
    ap.add_argument("--online", type=int, nargs=2, default=(5, 45), help="iterations of the two online runs")
    ap.add_argument("--offline", type=int, nargs=2, default=(100, 600), help="steps of the two offline runs")
    ap.add_argument("--scratch", default="runs/unit-costs")
    ap.add_argument("--out", default="results/reproduce/unit_costs.json")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    cfg = ExperimentConfig(seeds=(args.seed,))
    scratch = Path(args.scratch)
    scratch.mkdir(parents=True, exist_ok=True)
    lengths = {"offline": tuple(args.offline), "N": tuple(args.online), "S": tuple(args.online)}
    probes = _probes(cfg, args.seed, scratch, lengths)
    probes.sort(key=lambda p: -p[1] if p[0] in ("N", "S") else 0)  # the long online runs first
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        runs = list(pool.map(lambda p: _run(p, scratch), probes))
    costs = unit_costs(runs)
    s_it = s_iterations(costs, cfg.prior_steps, cfg.replay_iterations)
    rec = {"command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])]),
           "seed": args.seed, "jobs": args.jobs, "prior_steps": cfg.prior_steps,
           "replay_iterations": cfg.replay_iterations, "runs": runs,
           "costs": {k: {kk: round(vv, 4) for kk, vv in v.items()} for k, v in costs.items()},
           "s_iterations": s_it}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=2) + "\n")
    print(json.dumps(rec["costs"]), "s_iterations", s_it)
    return 0


if __name__ == "__main__":
    sys.exit(main())
