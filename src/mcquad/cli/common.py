"""Argument helpers shared by the command modules."""

from __future__ import annotations

import argparse
import json

from ..engines import ENGINES
from ..errors import InvalidArgument

INT64_MAX = 2**63 - 1


def integer(lo: int = 0, hi: int = INT64_MAX):
    """An argparse type: a decimal integer in ``[lo, hi]`` (huge ones: one-line errors, not overflows)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer in [{lo:,}, {hi:,}], got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def add_engine_args(p) -> None:
    p.add_argument("--engine", choices=ENGINES, default="joblib",
                   help="where jobs run: serial, joblib (local processes), dask or ray (default: %(default)s)")
    p.add_argument("--jobs", type=integer(1, 4096), default=None, help="workers (default: the usable cores)")
    p.add_argument("--address", default=None,
                   help="join a running Dask scheduler or Ray cluster at this address (default: start a "
                   "local one of --jobs workers; only with --engine dask or ray)")


def check_engine_args(args) -> None:
    """Refuse engine options that do not go together, before anything is written."""
    if args.address is not None and args.engine not in ("dask", "ray"):
        raise InvalidArgument(f"--address is for --engine dask or ray; engine {args.engine or 'default'!r} "
                              "runs on this machine")
    if args.address is not None:
        from ..cluster import check_address

        check_address(args.engine, args.address)  # a silent or foreign server: one line in seconds


def add_output_args(p) -> None:
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true",
                   help="replace an output of mcquad's that holds a different or damaged run (never a directory of "
                   "other files)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def parse_kwargs(pairs: list[str] | None, flag: str = "--env-kwarg") -> dict:
    """``["refine=100", "reward=smooth"]`` -> ``{"refine": 100, "reward": "smooth"}``.

    Values are read as JSON when they parse, else kept as strings.
    """
    out = {}
    for item in pairs or []:
        if "=" not in item or not item.split("=", 1)[0]:
            raise InvalidArgument(f"{flag} expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out
