"""``navol bench``: build benchmarks, evaluate agents, compare and report results.

Verbs: ``compare A B`` (paired difference in SR / SPL with bootstrap 95 % CI),
``report RESULTS... --out DIR`` (paper-style table, CSV, plots).
"""

from __future__ import annotations

import argparse
import json
import logging

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    """Add ``navol bench`` and its sub-verbs."""
    p = subparsers.add_parser("bench", help="benchmark: build, evaluate, compare, report",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="bench_verb", metavar="BENCH_VERB")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    c = sub.add_parser("compare", help="paired difference of two agents on the same episodes")
    c.add_argument("a", help="results file of agent A (.csv or .json)")
    c.add_argument("b", help="results file of agent B (.csv or .json)")
    c.add_argument("--seed", type=int, default=0, help="bootstrap seed [default: 0]")
    c.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples [default: 2000]")
    c.add_argument("--json", dest="json_out", default=None, help="also write the comparison as JSON here")
    c.set_defaults(func=cmd_compare)

    r = sub.add_parser("report", help="paper-style Markdown table, CSV and plots for several agents")
    r.add_argument("results", nargs="+", help="results files (.csv or .json), one per agent")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--benchmark", default=None,
                   help="benchmark directory: draws scene walls under failure traces")
    r.add_argument("--seed", type=int, default=0, help="bootstrap / failure-sample seed [default: 0]")
    r.add_argument("--failures", type=int, default=6, help="failure traces per agent [default: 6]")
    r.set_defaults(func=cmd_report)


def cmd_compare(args: argparse.Namespace) -> int:
    """Print the paired comparison B - A."""
    from navol.bench.comparison import compare_results
    from navol.bench.records import read_records

    cmp = compare_results(read_records(args.a), read_records(args.b), args.resamples, args.seed)
    print(cmp.to_text())
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump(cmp.to_dict(), fh, indent=1)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report directory and print where its files are."""
    from navol.bench.records import read_records
    from navol.bench.report import write_report

    results = [read_records(p) for p in args.results]
    lookup = None
    if args.benchmark:
        from navol.bench.benchmark import Benchmark

        lookup = Benchmark(args.benchmark).scene
    paths = write_report(results, args.out, seed=args.seed, num_failures=args.failures, scene_lookup=lookup)
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0
