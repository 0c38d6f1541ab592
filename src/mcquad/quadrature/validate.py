"""Argument checks for :mod:`mcquad.quadrature`, all in one place.

Every check raises :class:`mcquad.errors.InvalidArgument` (a ``ValueError``)
whose message names the argument and says what was expected.  The public
functions call :func:`validate` once, then hand plain, checked values to the
compiled kernels, which do no checking of their own.
"""

from __future__ import annotations

import functools
import math
import numbers
from typing import Any, NamedTuple

import numpy as np

from ..errors import InvalidArgument
from .sources import check_lengths, float_array, is_lazy, ragged

_UNSET = object()


class Ragged(NamedTuple):
    """S trajectories as one concatenated array: trajectory s is ``rewards[offsets[s]:offsets[s+1]]``."""

    rewards: np.ndarray  # (sum L_s,) float32 or float64, C-contiguous
    offsets: np.ndarray  # (S + 1,) int64

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)


_CHUNK = 1 << 18


def _all_finite(x: np.ndarray) -> bool:
    # Chunked so that no temporary is as large as the data (sets can be
    # hundreds of MB, memory mapped); np.isfinite is SIMD-vectorised.
    return all(np.isfinite(x[a:a + _CHUNK]).all() for a in range(0, x.shape[0], _CHUNK))


def _check_finite(arr: np.ndarray, name: str) -> None:
    if arr.size and not _all_finite(arr.reshape(-1)):
        bad = int(np.flatnonzero(~np.isfinite(arr.reshape(-1)))[0])
        raise InvalidArgument(f"{name} must be finite (no NaN or inf), found {arr.reshape(-1)[bad]} "
                              f"at index {bad}")


def _rewards(rewards) -> np.ndarray:
    arr = float_array(rewards, "rewards")
    if arr.ndim != 1:
        raise InvalidArgument(f"rewards must be 1-D (L,), got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InvalidArgument("rewards must hold at least one sample, got an empty array")
    _check_finite(arr, "rewards")
    return arr


def _trajectories(trajectories) -> Ragged:
    rewards, offsets = ragged(trajectories)
    if not rewards.size:
        return Ragged(rewards, offsets)
    # A source that vouches for its rewards (a loaded TrajectorySet: checksummed, read-only, scanned
    # once) is not scanned again: a sweep calls the samplers many times on one set.
    if getattr(trajectories, "rewards_known_finite", False):
        return Ragged(rewards, offsets)
    if not _all_finite(rewards):
        bad = int(np.flatnonzero(~np.isfinite(rewards))[0])
        s = int(np.searchsorted(offsets, bad, side="right") - 1)
        raise InvalidArgument(f"rewards must be finite (no NaN or inf), found {rewards[bad]} "
                              f"in trajectory {s} at index {bad - offsets[s]}")
    return Ragged(rewards, offsets)


def _h(h, name: str = "h") -> int:
    msg = f"{name} must be an integer >= 1, got {h!r}"
    if isinstance(h, (bool, np.bool_)):
        raise InvalidArgument(msg)
    if isinstance(h, numbers.Integral):
        h = int(h)
    elif isinstance(h, numbers.Real) and math.isfinite(h) and float(h).is_integer():
        h = int(float(h))  # 4.0 is accepted as 4; 4.5, nan, inf are not
    else:
        raise InvalidArgument(msg)
    if h < 1:
        raise InvalidArgument(msg)
    # Any h >= L - 1 observes only the two ends; capping keeps huge h exact and inside int64 kernels.
    return min(h, 2**62)


def _tol(tol, name: str = "tol") -> float:
    if isinstance(tol, (bool, np.bool_)) or not isinstance(tol, numbers.Real):
        raise InvalidArgument(f"{name} must be a number >= 0, got {tol!r}")
    tol = float(tol)
    if math.isnan(tol) or tol < 0:
        raise InvalidArgument(f"{name} must be a number >= 0 (not NaN), got {tol!r}")
    return tol


def point_budget(max_points, lo: int, what: str = "") -> int:
    """``max_points`` as an int ``>= lo`` (an integral float such as 40.0 is accepted, as ``h`` is;
    beyond int64 it means no limit); InvalidArgument naming it otherwise. ``what``: e.g. `` for rule 'simpson'``."""
    if isinstance(max_points, numbers.Real) and not isinstance(max_points, numbers.Integral) \
            and math.isfinite(max_points) and float(max_points).is_integer():
        max_points = int(float(max_points))
    bad = isinstance(max_points, (bool, np.bool_)) or not isinstance(max_points, numbers.Integral)
    if bad or max_points < lo:
        raise InvalidArgument(f"max_points must be an integer >= {lo}{what}, got {max_points!r}")
    return min(int(max_points), np.iinfo(np.int64).max)


def _many(values, check, name: str) -> list:
    try:
        items = list(np.asarray(values, dtype=object).reshape(-1))
    except (TypeError, ValueError):
        raise InvalidArgument(f"{name} must be a sequence of numbers, got {values!r}") from None
    return [check(v, f"{name}[{k}]") for k, v in enumerate(items)]


def _dt(dt) -> float:
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real) \
            or not (math.isfinite(dt) and float(dt) > 0):
        raise InvalidArgument(f"dt must be a positive finite number, got {dt!r}")
    return float(dt)


def _gamma(gamma) -> float:
    if isinstance(gamma, (bool, np.bool_)) or not isinstance(gamma, numbers.Real) or not (0 < float(gamma) <= 1):
        raise InvalidArgument(f"gamma must be in (0, 1], got {gamma!r}")
    return float(gamma)


class Checked(NamedTuple):
    rewards: np.ndarray | None
    ragged: Ragged | None
    source: object | None  # a lazy reward source (then ragged is None)
    h: int | None
    hs: list | None
    tol: float | None
    tols: np.ndarray | None
    dt: float
    gamma: float
    rule: Any  # the registered Rule (None where no rule was asked for)
    accept: str | None


def validate(*, rewards=_UNSET, trajectories=_UNSET, h=_UNSET, hs=_UNSET, tol=_UNSET, tols=_UNSET,
             dt=1.0, gamma=1.0, rule=_UNSET, accept=_UNSET) -> Checked:
    """Check the arguments of a quadrature call; return them normalised.

    Only the arguments passed are checked.  ``rewards`` becomes a C-contiguous
    float32/float64 (L,) array; ``trajectories`` (a TrajectorySet, an ArraySource,
    a sequence of 1-D arrays, or an (S, L) array) a :class:`Ragged` (concatenated
    rewards and offsets, checked for finiteness in one pass), or, for a lazy
    reward source (:mod:`.sources`), ``source`` (its lengths checked); ``rule`` the registered
    :class:`~mcquad.quadrature.rules.Rule`; ``accept`` a mode that rule knows.
    """
    from .rules import get_rule  # late: rules imports nothing from here, but keep the graph obvious

    dt = _dt(dt)
    gamma = _gamma(gamma)
    r = _rewards(rewards) if rewards is not _UNSET else None
    rg = src = None
    if trajectories is not _UNSET:
        if is_lazy(trajectories):
            check_lengths(trajectories.lengths, "source.lengths")
            src = trajectories
        else:
            rg = _trajectories(trajectories)
    h_ = _h(h) if h is not _UNSET else None
    hs_ = _many(hs, _h, "hs") if hs is not _UNSET else None
    tol_ = _tol(tol) if tol is not _UNSET else None
    tols_ = np.array(_many(tols, _tol, "tols"), dtype=np.float64) if tols is not _UNSET else None
    rule_ = get_rule(rule) if rule is not _UNSET else None
    acc = None
    if accept is not _UNSET:
        modes = rule_.accept_modes if rule_ is not None else ("fine", "coarse")
        if accept not in modes:
            valid = ", ".join(repr(m) for m in modes)
            where = f" for rule {rule_.name!r}" if rule_ is not None else ""
            raise InvalidArgument(f"unknown accept mode {accept!r}{where} (valid: {valid})")
        acc = accept
    return Checked(r, rg, src, h_, hs_, tol_, tols_, dt, gamma, rule_, acc)


def finite_result(values):
    """``values`` (a float or an (S,) or (n, S) array of integrals) unchanged when finite.

    Finite rewards can still overflow float64 when summed (|r| near 1e308): raise
    InvalidArgument naming the trajectory instead of returning inf or NaN.
    """
    v = np.asarray(values)
    if not np.all(np.isfinite(v)):
        k = int(np.flatnonzero(~np.isfinite(v.reshape(-1)))[0])
        where = f" (trajectory {k % v.shape[-1]})" if v.ndim else ""
        raise InvalidArgument(f"the integral overflows float64{where}: the rewards are too large, "
                              "scale them down")
    return values


def finite_results(fn):
    """Decorate a public quadrature function: its values (a float, a QuadResult's value, or the
    first array of a ``(values, n_points)`` pair) pass through :func:`finite_result`."""
    @functools.wraps(fn)
    def checked(*args, **kwargs):
        out = fn(*args, **kwargs)
        finite_result(out[0] if isinstance(out, tuple) else getattr(out, "value", out))
        return out
    return checked
