"""The ``mcquad`` command.  Each command group lives in its own module with a
``register(subparsers)`` function.  A user error, whether argparse finds it or
mcquad does, prints one line ``mcquad COMMAND: error: ...`` and exits 2; an error raised by
the user's own code (a policy, a reward function) is that one line too, naming the function
and its exception, and ``--traceback`` prints the function's full traceback before it."""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from ..errors import McquadError

# modules under mcquad.cli, each providing register(subparsers)
_COMMAND_MODULES = ("data", "experiment", "train", "minari_io", "evaluate", "import_rewards")


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage block): ``--help`` shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = Parser(prog="mcquad",
                    description="Continuous-time Monte-Carlo policy evaluation under an observation budget.")
    parser.add_argument("--version", action="version", version=f"mcquad {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        import_module(f"{__name__}.{name}").register(sub)
    for p in sub.choices.values():  # every command takes --quiet, whether or not it has bars to hide
        if "--quiet" not in p._option_string_actions:
            p.add_argument("--quiet", action="store_true", help="no progress bars")
        p.add_argument("--traceback", action="store_true",
                       help="on an error raised by your own code (a policy, a reward function), print its "
                       "full traceback too")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version (0) or a usage error already printed (2)
        return e.code if isinstance(e.code, int) else 2
    if not getattr(args, "func", None):
        print("mcquad: error: a command is required (see mcquad --help)", file=sys.stderr)
        return 2
    try:
        rc = args.func(args)
    except McquadError as e:
        if getattr(args, "traceback", False) and e.__cause__ is not None:
            import traceback

            traceback.print_exception(e.__cause__, file=sys.stderr)
        return _fail(args.command, str(e))
    except OSError as e:  # a path the system refuses (permissions, a full or read-only disk, ...)
        return _fail(args.command, f"{e.strerror or e}: {e.filename!r}" if e.filename else str(e))
    except MemoryError:
        return _fail(args.command, "out of memory: ask for fewer start states, a shorter horizon or a "
                                   "smaller budget")
    except KeyboardInterrupt:
        print("mcquad: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


def _fail(command: str, message: str) -> int:
    print(f"mcquad {command}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
