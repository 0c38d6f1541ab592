"""Argument helpers shared by the command modules."""

from __future__ import annotations

import json

from ..engines import ENGINES
from ..errors import InvalidArgument


def add_engine_args(p) -> None:
    p.add_argument("--engine", choices=ENGINES, default="joblib", help="where jobs run (default: joblib)")
    p.add_argument("--jobs", type=int, default=None, help="workers (default: usable cores)")
    p.add_argument("--address", default=None, help="join an existing Dask scheduler / Ray cluster")


def add_output_args(p) -> None:
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="replace an output that holds a different run")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def parse_kwargs(pairs: list[str] | None) -> dict:
    """``["refine=100", "reward=smooth"]`` -> ``{"refine": 100, "reward": "smooth"}`` (values as JSON when they parse)."""
    out = {}
    for item in pairs or []:
        if "=" not in item:
            raise InvalidArgument(f"--env-kwarg expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out
