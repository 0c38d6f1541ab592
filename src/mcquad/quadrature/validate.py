"""Argument checks for :mod:`mcquad.quadrature`, all in one place.

Every check raises :class:`mcquad.errors.InvalidArgument` (a ``ValueError``)
whose message names the argument and says what was expected, in one line.  The public
functions call :func:`validate` once, then hand plain, checked values to the
compiled kernels, which do no checking of their own.  A bool is never a number
here (``gamma=True``, ``h=True`` are refused), and the one integer rule
(:func:`integer`: an int, or an integral float such as ``4.0``) serves every
count (``h``, ``max_points``, ``min_step``, and ``budget`` in :func:`mcquad.evaluate`).
The reward sources' own arguments (:func:`ragged`, :func:`check_lengths`,
:func:`check_pairs`, :func:`callback_args`) are checked here too.
"""

from __future__ import annotations

import functools
import math
import numbers
from typing import Any, NamedTuple

import numpy as np

from ..errors import InvalidArgument

_UNSET = object()

INT_CAP = 2**62
"""Counts beyond this are capped (any h >= L - 1 observes only the two ends; a budget beyond any
trajectory is no limit), so huge values stay exact inside int64 kernels."""


def is_number(x) -> bool:
    """True for a real number that is not a bool (``True`` is an ``int`` to Python, never a number here)."""
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def integer(x, name: str, lo: int, what: str = "") -> int:
    """``x`` as an int ``>= lo``, capped at :data:`INT_CAP`; an integral float (``4.0``) is accepted,
    ``4.5``, NaN, inf, bools and strings are not.  ``what``: e.g. `` for rule 'simpson'``."""
    if is_number(x) and not isinstance(x, numbers.Integral) and math.isfinite(x) and float(x).is_integer():
        x = int(float(x))
    if not is_number(x) or not isinstance(x, numbers.Integral) or x < lo:
        raise InvalidArgument(f"{name} must be an integer >= {lo}{what}, got {x!r}")
    return min(int(x), INT_CAP)


def float_array(a, name: str) -> np.ndarray:
    """``a`` as a C-contiguous float32/float64 array (float32 kept: MuJoCo sets store it)."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"{name} must be an array of real numbers: {e}") from None
    if arr.dtype not in (np.float32, np.float64):
        if arr.dtype.kind not in "biuf":
            raise InvalidArgument(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
        arr = arr.astype(np.float64)
    # Not np.ascontiguousarray alone: it turns a scalar into shape (1,), which would pass as a trajectory.
    return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)


def _offsets(offsets, n_rewards: int) -> np.ndarray:
    o = np.asarray(offsets)
    if o.ndim != 1 or o.dtype.kind not in "iu" or len(o) < 1:
        raise InvalidArgument(f"offsets must be a 1-D integer array (S + 1,), got shape {o.shape} "
                              f"dtype {o.dtype}")
    o = np.ascontiguousarray(o, dtype=np.int64)
    if o[0] != 0 or o[-1] != n_rewards:
        raise InvalidArgument(f"offsets must start at 0 and end at len(rewards) = {n_rewards}, "
                              f"got {o[0]} and {o[-1]}")
    bad = np.flatnonzero(np.diff(o) < 1)
    if bad.size:
        raise InvalidArgument(f"offsets: trajectory {int(bad[0])} is empty (every trajectory needs a reward)")
    return o


def ragged(trajectories, offsets=None) -> tuple[np.ndarray, np.ndarray]:
    """S trajectories as ``(rewards (sum L_s,) float32|float64, offsets (S + 1,) int64)``, not copied if
    possible.

    ``trajectories``: a flat array with ``offsets``; an object with ``.rewards``
    (flat) and ``.offsets`` (a TrajectorySet, an :class:`~.sources.ArraySource`); an
    (S, L) array; or a sequence of 1-D arrays.  A 1-D array of numbers alone is
    refused: it is one trajectory, not S of them (pass ``[r]``).  Finiteness is
    not checked here.
    """
    if offsets is not None:
        rewards = float_array(trajectories, "rewards")
        if rewards.ndim != 1:
            raise InvalidArgument(f"rewards must be 1-D when offsets are given, got shape {rewards.shape}")
        return rewards, _offsets(offsets, rewards.shape[0])
    if hasattr(trajectories, "rewards") and hasattr(trajectories, "offsets"):
        # A TrajectorySet already guarantees 1-D, float, non-empty pieces; np.asarray drops
        # the memmap subclass without copying.
        rewards = np.asarray(trajectories.rewards)
        if rewards.dtype not in (np.float32, np.float64) or not rewards.flags.c_contiguous \
                or rewards.ndim != 1:
            rewards = float_array(rewards, "trajectories.rewards")
            if rewards.ndim != 1:
                raise InvalidArgument(f"trajectories.rewards must be 1-D, got shape {rewards.shape}")
        return rewards, _offsets(trajectories.offsets, rewards.shape[0])
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        # (S, L): S trajectories of equal length, viewed without copying.
        arr = float_array(trajectories, "trajectories")
        S, L = arr.shape
        if S and L == 0:
            raise InvalidArgument("trajectories[0] is empty: every trajectory needs at least one reward")
        return arr.reshape(-1), np.arange(S + 1, dtype=np.int64) * L
    if isinstance(trajectories, np.ndarray) and trajectories.ndim != 1:
        raise InvalidArgument(f"trajectories must be an (S, L) array or a sequence of 1-D arrays, "
                              f"got an array of shape {trajectories.shape}")
    if isinstance(trajectories, np.ndarray) and trajectories.dtype != object:
        raise InvalidArgument(f"trajectories must be a sequence of 1-D reward arrays, got one 1-D array of "
                              f"shape {trajectories.shape} (for a single trajectory pass [rewards])")
    if isinstance(trajectories, (str, bytes)) or not hasattr(trajectories, "__len__"):
        raise InvalidArgument("trajectories must be a TrajectorySet, a reward source or a sequence of 1-D "
                              f"reward arrays, got {type(trajectories).__name__}")
    pieces = []
    for s, r in enumerate(trajectories):
        a = float_array(r, f"trajectories[{s}]")
        if a.ndim != 1:
            raise InvalidArgument(f"trajectories[{s}] must be 1-D, got shape {a.shape}")
        if a.shape[0] == 0:
            raise InvalidArgument(f"trajectories[{s}] is empty: every trajectory needs at least one reward")
        pieces.append(a)
    lengths = np.array([len(a) for a in pieces], dtype=np.int64)
    offsets = np.zeros(len(pieces) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    dtype = np.float32 if pieces and all(a.dtype == np.float32 for a in pieces) else np.float64
    rewards = np.concatenate(pieces, dtype=dtype) if pieces else np.zeros(0, dtype)
    return rewards, offsets


def check_lengths(lengths, name: str = "lengths") -> np.ndarray:
    """``lengths`` as an (S,) int64 array of values >= 1; InvalidArgument naming ``name`` otherwise."""
    L = np.asarray(lengths)
    if L.ndim != 1 or L.dtype.kind not in "iu":
        raise InvalidArgument(f"{name} must be a 1-D integer array, got shape {L.shape} dtype {L.dtype}")
    if L.dtype.kind == "u" and L.size and L.max() > np.iinfo(np.int64).max:
        raise InvalidArgument(f"{name} must fit in int64")
    L = np.ascontiguousarray(L, dtype=np.int64)
    if np.any(L < 1):
        raise InvalidArgument(f"{name} must all be >= 1, got {int(L.min())}")
    return L


def check_pairs(lengths: np.ndarray, traj, idx) -> tuple[np.ndarray, np.ndarray]:
    """``(traj, idx)`` as equal-length int64 arrays of valid pairs; InvalidArgument otherwise."""
    t = np.asarray(traj)
    i = np.asarray(idx)
    ints = t.dtype.kind in "iu" and i.dtype.kind in "iu"
    if t.ndim != 1 or i.shape != t.shape or (t.size and not ints):
        raise InvalidArgument(f"traj and idx must be 1-D integer arrays of equal length, got shapes "
                              f"{t.shape} and {i.shape}")
    t = t.astype(np.int64, copy=False)
    i = i.astype(np.int64, copy=False)
    if t.size and (t.min() < 0 or t.max() >= len(lengths)):
        raise InvalidArgument(f"traj must be in [0, {len(lengths)}), got {int(t.min())}..{int(t.max())}")
    if t.size and (i.min() < 0 or np.any(i >= lengths[t])):
        k = int(np.flatnonzero((i < 0) | (i >= lengths[t]))[0])
        raise InvalidArgument(f"idx[{k}] = {int(i[k])} is outside trajectory {int(t[k])} "
                              f"(length {int(lengths[t[k]])})")
    return t, i


def callback_args(fn, max_evaluations) -> int | None:
    """The arguments of :class:`~.sources.CallbackSource` besides its lengths: ``fn`` callable,
    ``max_evaluations`` an int >= 0 (returned) or None."""
    if not callable(fn):
        raise InvalidArgument(f"fn must be callable, got {type(fn).__name__}")
    if max_evaluations is None:
        return None
    if not is_number(max_evaluations) or not isinstance(max_evaluations, numbers.Integral) or max_evaluations < 0:
        raise InvalidArgument(f"max_evaluations must be an integer >= 0 or None, got {max_evaluations!r}")
    return int(max_evaluations)


def is_lazy(obj) -> bool:
    """True for a reward source the samplers must query pair by pair (not one backed by arrays)."""
    return (not (hasattr(obj, "rewards") and hasattr(obj, "offsets"))
            and hasattr(obj, "lengths") and callable(getattr(obj, "values", None)))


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


def _tol(tol, name: str = "tol") -> float:
    if not is_number(tol):
        raise InvalidArgument(f"{name} must be a number >= 0, got {tol!r}")
    tol = float(tol)
    if math.isnan(tol) or tol < 0:
        raise InvalidArgument(f"{name} must be a number >= 0 (not NaN), got {tol!r}")
    return tol


def _many(values, check, name: str) -> list:
    try:
        items = list(np.asarray(values, dtype=object).reshape(-1))
    except (TypeError, ValueError):
        raise InvalidArgument(f"{name} must be a sequence of numbers, got {values!r}") from None
    return [check(v, f"{name}[{k}]") for k, v in enumerate(items)]


def _h(h, name: str) -> int:
    return integer(h, name, 1)


def _dt(dt) -> float:
    if not is_number(dt) or not (math.isfinite(dt) and float(dt) > 0):
        raise InvalidArgument(f"dt must be a positive finite number, got {dt!r}")
    return float(dt)


def _gamma(gamma) -> float:
    if not is_number(gamma) or not (0 < float(gamma) <= 1):
        raise InvalidArgument(f"gamma must be in (0, 1], got {gamma!r}")
    return float(gamma)


def _pivots(pivots) -> np.ndarray:
    """``pivots`` as a (P,) int64 array, strictly increasing and >= 0."""
    try:
        arr = np.asarray(pivots)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"pivots must be a 1-D array of integers: {e}") from None
    if arr.ndim != 1:
        raise InvalidArgument(f"pivots must be a 1-D array of integers, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, np.int64)
    if arr.dtype.kind not in "iu":
        raise InvalidArgument(f"pivots must be integers (fine-step indices), got dtype {arr.dtype}")
    if arr.dtype.kind == "u" and arr.max() > np.iinfo(np.int64).max:
        raise InvalidArgument("pivots must fit in int64")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr[0] < 0:
        raise InvalidArgument(f"pivots must be >= 0, got {arr[0]}")
    bad = np.flatnonzero(np.diff(arr) <= 0)
    if bad.size:
        k = int(bad[0])
        raise InvalidArgument(f"pivots must be strictly increasing, got {arr[k]} then {arr[k + 1]} "
                              f"at index {k + 1}")
    return arr


def _rule(rule, extra: tuple):
    """The registered Rule called ``rule``, or ``rule`` itself when it is one of the names ``extra``
    (a sampler's own value, such as neighbour's ``"cubic"``)."""
    from .rules import get_rule  # late: rules imports nothing from here, but keep the graph obvious

    if isinstance(rule, str) and rule in extra:
        return rule
    try:
        return get_rule(rule)
    except InvalidArgument as e:
        if not extra:
            raise
        raise InvalidArgument(f"{e} or {', '.join(repr(x) for x in extra)}") from None


class Checked(NamedTuple):
    """The arguments of one call, checked and normalised (None where not passed)."""

    rewards: np.ndarray | None
    ragged: Ragged | None
    source: object | None  # a lazy reward source (then ragged is None)
    h: int | None
    hs: list | None
    tol: float | None  # 0.0 for tol=None when max_points was passed too (no tolerance stop)
    tols: np.ndarray | None
    max_points: int | None  # None: no point budget
    pivots: np.ndarray | None
    min_step: int | None
    dt: float
    gamma: float
    rule: Any  # the registered Rule, a name of ``extra_rules``, or None where no rule was asked for
    accept: str | None
    parallel: bool

    @property
    def n_trajectories(self) -> int:
        """S, for a call over trajectories."""
        if self.source is not None:
            return len(self.source.lengths)  # type: ignore[attr-defined]
        return len(self.ragged.offsets) - 1  # type: ignore[union-attr]


def validate(*, rewards=_UNSET, trajectories=_UNSET, h=_UNSET, hs=_UNSET, tol=_UNSET, tols=_UNSET,
             max_points=_UNSET, pivots=_UNSET, min_step=_UNSET, dt=1.0, gamma=1.0, rule=_UNSET,
             accept=_UNSET, parallel=False, sampler: str = "", extra_rules: tuple = (), min_points=None,
             order_in=None) -> Checked:
    """Check the arguments of a quadrature call; return them normalised as a :class:`Checked`.

    Only the arguments passed are checked.  ``rewards`` becomes a C-contiguous
    float32/float64 (L,) array; ``trajectories`` (a TrajectorySet, an ArraySource,
    a sequence of 1-D arrays, or an (S, L) array) a :class:`Ragged` (concatenated
    rewards and offsets, checked for finiteness in one pass), or, for a lazy
    reward source (:mod:`.sources`), ``source`` (its lengths checked); ``rule`` the registered
    :class:`~mcquad.quadrature.rules.Rule` (or one of the names ``extra_rules``); ``accept`` a mode
    that rule knows; ``parallel`` a bool.

    With ``max_points`` passed, the call stops on a tolerance, a point budget or both (the samplers
    ``sampler`` names in its message): ``tol=None`` means no tolerance (0.0), ``max_points=None`` no
    budget, not both.  ``max_points`` is an integer ``>= min_points`` (default: the rule's
    ``min_points``, else 2).  ``order_in=(lo, hi)``: the rule's order must lie in it (``sampler``
    needs a local error model).  ``min_step``, like ``h``, an integer >= 1; ``pivots`` a strictly
    increasing (P,) int64 array of indices >= 0.
    """
    dt = _dt(dt)
    gamma = _gamma(gamma)
    if not isinstance(parallel, (bool, np.bool_)):
        raise InvalidArgument(f"parallel must be True or False, got {parallel!r}")
    r = _rewards(rewards) if rewards is not _UNSET else None
    rg = src = None
    if trajectories is not _UNSET:
        if is_lazy(trajectories):
            check_lengths(trajectories.lengths, "source.lengths")
            src = trajectories
        else:
            rg = _trajectories(trajectories)
    h_ = _h(h, "h") if h is not _UNSET else None
    hs_ = _many(hs, _h, "hs") if hs is not _UNSET else None
    mp = None
    if max_points is not _UNSET:
        if (tol is _UNSET or tol is None) and max_points is None:
            raise InvalidArgument(f"{sampler or 'this sampler'} needs tol or max_points (got neither)")
        tol = 0.0 if tol is _UNSET or tol is None else tol
    tol_ = _tol(tol) if tol is not _UNSET else None
    tols_ = np.array(_many(tols, _tol, "tols"), dtype=np.float64) if tols is not _UNSET else None
    rule_ = _rule(rule, extra_rules) if rule is not _UNSET else None
    if max_points is not _UNSET and max_points is not None:
        if min_points is None and rule_ is not None and not isinstance(rule_, str):
            mp = integer(max_points, "max_points", rule_.min_points, f" for rule {rule_.name!r}")
        else:
            mp = integer(max_points, "max_points", 2 if min_points is None else min_points)
    if order_in is not None and rule_ is not None:
        lo_, hi_ = order_in
        if not (isinstance(rule_.order, int) and lo_ <= rule_.order <= hi_) or rule_.panel < 1:
            raise InvalidArgument(f"rule {rule_.name!r} has order {rule_.order!r}; {sampler} needs an order "
                                  f"in {lo_}..{hi_}")
    acc = None
    if accept is not _UNSET:
        modes = rule_.accept_modes if rule_ is not None else ("fine", "coarse")
        if accept not in modes:
            valid = ", ".join(repr(m) for m in modes)
            where = f" for rule {rule_.name!r}" if rule_ is not None else ""
            raise InvalidArgument(f"unknown accept mode {accept!r}{where} (valid: {valid})")
        acc = accept
    return Checked(r, rg, src, h_, hs_, tol_, tols_, mp, _pivots(pivots) if pivots is not _UNSET else None,
                   integer(min_step, "min_step", 1) if min_step is not _UNSET else None, dt, gamma, rule_, acc,
                   bool(parallel))


def lengths_and_counts(lengths, n_points) -> tuple[np.ndarray, np.ndarray]:
    """The arguments of :func:`~mcquad.quadrature.h_hat`: ``lengths`` (S,) ints >= 1 (or an object with
    ``.lengths``), ``n_points`` (..., S) ints with ``2 <= n_s <= L_s`` (1 where ``L_s == 1``)."""
    if hasattr(lengths, "lengths"):  # a TrajectorySet or a reward source
        lengths = lengths.lengths
    L = np.asarray(lengths)
    n = np.asarray(n_points)
    if L.ndim != 1 or L.dtype.kind not in "iu":
        raise InvalidArgument(f"lengths must be a 1-D integer array, got shape {L.shape} dtype {L.dtype}")
    if n.ndim < 1 or n.shape[-1] != L.shape[0] or n.dtype.kind not in "iu":
        raise InvalidArgument(f"n_points must be an integer array of shape (..., {L.shape[0]}), "
                              f"got shape {n.shape} dtype {n.dtype}")
    if np.any(L < 1):
        raise InvalidArgument("lengths must all be >= 1")
    if np.any(n[..., L > 1] < 2) or np.any(n > L):
        raise InvalidArgument("n_points must satisfy 2 <= n_s <= L_s (1 when L_s == 1)")
    return L, n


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
