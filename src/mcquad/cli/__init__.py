"""The ``mcquad`` command.  Each command group lives in its own module with a
``register(subparsers)`` function; user errors print one line and exit 2."""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from ..errors import McquadError

# modules under mcquad.cli, each providing register(subparsers)
_COMMAND_MODULES = ("data", "experiment", "train", "minari_io", "evaluate", "import_rewards")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="mcquad",
        description="Continuous-time Monte-Carlo policy evaluation under an observation budget.")
    parser.add_argument("--version", action="version", version=f"mcquad {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except McquadError as e:
        print(f"mcquad {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mcquad: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
