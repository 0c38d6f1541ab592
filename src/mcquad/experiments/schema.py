"""Small checks for sweep-spec values: each raises one-line :class:`InvalidArgument` naming where.

A *check* is a callable ``check(value, where) -> value`` returning the value
(possibly converted, e.g. an int given for a float field) or raising.  ``where``
names the key, e.g. ``"figure1.toml: env[0].n_starts"``.  Spec keys
(:mod:`.spec`), method parameters and method options (:mod:`.methods`) are all
checked with these.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from typing import Any

from ..errors import InvalidArgument

Check = Callable[[Any, str], Any]


def _fail(where: str, message: str, value) -> None:
    raise InvalidArgument(f"{where}: {message}, got {value!r}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def integer(*, min: int | None = None, max: int | None = None, integral_float: bool = False) -> Check:
    """An int (not a bool) in ``[min, max]``; ``integral_float`` also accepts floats like 4.0, kept as given."""
    def check(v, where):
        ok = isinstance(v, int) and not isinstance(v, bool)
        if integral_float and isinstance(v, float) and math.isfinite(v) and v.is_integer():
            ok = True
        if not ok:
            _fail(where, "must be an integer", v)
        if min is not None and v < min:
            _fail(where, f"must be >= {min}", v)
        if max is not None and v > max:
            _fail(where, f"must be <= {max:,}", v)
        return v
    return check


def number(*, min: float | None = None, max: float | None = None, min_open: bool = False,
           max_open: bool = False, to_float: bool = True) -> Check:
    """A finite int or float (not a bool) within the bounds; returned as float when ``to_float``."""
    def check(v, where):
        if not _is_number(v) or not math.isfinite(v):
            _fail(where, "must be a finite number", v)
        if min is not None and (v <= min if min_open else v < min):
            _fail(where, f"must be {'>' if min_open else '>='} {min:g}", v)
        if max is not None and (v >= max if max_open else v > max):
            _fail(where, f"must be {'<' if max_open else '<='} {max:g}", v)
        return float(v) if to_float else v
    return check


def _of_type(kind: type, message: str) -> Check:
    def check(v, where):
        if not isinstance(v, kind):
            _fail(where, message, v)
        return v
    return check


def boolean() -> Check:
    return _of_type(bool, "must be true or false")


def string() -> Check:
    return _of_type(str, "must be a string")


def choice(options: Callable[[], Mapping | tuple] | tuple) -> Check:
    """One of ``options`` (a tuple, or a callable giving the current names of a registry)."""
    def check(v, where):
        valid = tuple(options() if callable(options) else options)
        if not isinstance(v, str) or v not in valid:
            _fail(where, f"must be one of {', '.join(repr(o) for o in valid)}", v)
        return v
    return check


def path_component() -> Check:
    """A non-empty string usable as one file or directory name: no '/', '\\', NUL, '.' or '..'."""
    def check(v, where):
        if not isinstance(v, str) or not v or v in (".", "..") or any(c in v for c in "/\\\0"):
            _fail(where, "must be a non-empty name without '/', '\\', NUL, and not '.' or '..'", v)
        return v
    return check


def table() -> Check:
    inner = _of_type(dict, "must be a table")
    return lambda v, where: dict(inner(v, where))


def list_of(item: Check, *, non_empty: bool = True) -> Check:
    def check(v, where):
        if not isinstance(v, list) or (non_empty and not v):
            _fail(where, "must be a non-empty list" if non_empty else "must be a list", v)
        return tuple(item(x, f"{where}[{i}]") for i, x in enumerate(v))
    return check


def check_keys(data: Mapping, known: Mapping[str, Check], where: str, *, path: str = "", required=()) -> dict:
    """Check every key of the table ``data`` against ``known``; unknown and missing required keys fail.

    where : the file (or spec) the table comes from; path : the table's place in it (``"env[0]"``).
    Returns ``{key: checked value}`` for the keys present.
    """
    def at(k):
        return f"{path}.{k}" if path else k

    if not isinstance(data, Mapping):
        _fail(f"{where}: {path or 'the spec'}", "must be a table", data)
    for k in data:  # first: a misspelled key explains a missing one
        if k not in known:
            close = difflib.get_close_matches(str(k), list(known), n=1)
            hint = f" (did you mean {at(close[0])!r}?)" if close else f" (known: {', '.join(sorted(known))})"
            raise InvalidArgument(f"{where}: unknown key {at(k)!r}{hint}")
    for k in required:
        if k not in data:
            raise InvalidArgument(f"{where}: missing the key {at(k)!r}")
    return {k: known[k](v, f"{where}: {at(k)}") for k, v in data.items()}
