"""``navol reproduce``: the paper's experiment (NavOL against its prior and the same compute spent
offline, with ablations), in resumable stages whose artifacts are committed under results/reproduce.

  navol reproduce --print                        every command, nothing run
  navol reproduce --stage O --jobs 2             the offline priors of all seeds, two at a time
  navol reproduce --stage all --jobs 2           everything still to do, then the report
  navol reproduce --stage eval                   evaluate every trained stage not evaluated yet
  navol reproduce --stage report                 docs/results.md from the committed records
  navol reproduce --stage N-latest/seed-1        one stage (and what it needs)

A finished stage is skipped; a killed one continues (see navol.experiment.runner). Arms and their
budgets: navol.experiment.plan.
"""

from __future__ import annotations

import argparse

from navol.cli.argtypes import positive_int


def register(subparsers) -> None:
    p = subparsers.add_parser("reproduce", help="the paper's experiment in resumable stages (arms, seeds, "
                              "same-compute control, ablations, report)", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stage", default="all", help="all | eval | report | an arm (O, N-latest, N-replay, B, S, "
                   "N-rho1, ..., select, heldout) | a stage (ARM/seed-K, eval:ARM/seed-K); several, comma-separated, share "
                   "the --jobs cores")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="training seeds of O, N, B, S [default: 0 1 2]")
    p.add_argument("--minutes", nargs="+", default=[], metavar="ARM=M",
                   help="per-arm CPU-minute budgets instead of the arm's update count (O = its pretraining after "
                   "collection; N, B, S whole)")
    p.add_argument("--budget-unit", choices=("work", "cpu"), default="work",
                   help="work: every arm makes a fixed number of updates, the same on any machine; cpu: CPU-minute "
                   "budgets (the first seeds ran so) [default: work]")
    p.add_argument("--jobs", type=positive_int, default=1, help="stages run side by side, one core each [default: 1]")
    p.add_argument("--results", default="results/reproduce", help="committed artifacts [default: results/reproduce]")
    p.add_argument("--work", default="runs/reproduce", help="datasets and run directories [default: runs/reproduce]")
    p.add_argument("--docs", default="docs/results.md", help="report written by --stage report")
    p.add_argument("--print", dest="dry", action="store_true", help="show the commands, run nothing")
    p.set_defaults(func=cmd_reproduce)


def _config(args):
    from navol.errors import ConfigError
    from navol.experiment.plan import ExperimentConfig

    minutes = {}
    for item in args.minutes:
        arm, sep, val = item.partition("=")
        try:
            minutes[arm] = float(val)
        except ValueError:
            sep = ""
        if not sep:
            raise ConfigError(f"--minutes: expected ARM=MINUTES (e.g. N=40), got {item!r}")
    kw = {"results": args.results, "work": args.work, "minutes": minutes, "budget_unit": args.budget_unit}
    if args.seeds is not None:
        kw["seeds"] = tuple(args.seeds)
        kw["ablation_seeds"] = (args.seeds[0],)
    return ExperimentConfig(**kw)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run (or print) the requested stages of the experiment, or write its report."""
    from navol.experiment.orchestra import Experiment

    exp = Experiment(_config(args), jobs=args.jobs, dry=args.dry)
    if args.stage == "report":
        path = exp.report(args.docs)
        print(f"report written to {path}")
        return 0
    exp.run(args.stage)
    if args.stage == "all" and not args.dry:
        print(f"report written to {exp.report(args.docs)}")
    return 0
