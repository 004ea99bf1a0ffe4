"""The ``navol`` command: one verb per workflow.

Each verb lives in its own module under ``navol.cli`` exposing
``register(subparsers)``; heavy imports happen inside the command functions so
``navol --help`` stays fast. Logging is configured here and nowhere else.
Command functions return an exit code (0 = success).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from navol import __version__
from navol.errors import NavolError

#: Modules that contribute verbs, in help order. A module listed here must exist.
COMMAND_MODULES = (
    "navol.cli.demo",
    "navol.cli.scenes",
    "navol.cli.plan",
    "navol.cli.sim",
    "navol.cli.policy",
    "navol.cli.data",
    "navol.cli.train",
    "navol.cli.bench",
    "navol.cli.serve",
    "navol.cli.viz",
    "navol.cli.reproduce",
)

log = logging.getLogger("navol")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available verb registered."""
    parser = argparse.ArgumentParser(prog="navol", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"navol {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:  # verb not built yet
                continue
            raise
        mod.register(sub)
    return parser


def setup_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Console logging for the CLI: INFO by default, DEBUG with -vv, WARNING with -q."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose >= 2 else logging.INFO)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr, force=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``navol`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose, args.quiet)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except NavolError as e:
        log.error("%s", e)
        return 1
    except KeyboardInterrupt:
        log.error("interrupted")
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
