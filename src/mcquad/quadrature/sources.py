"""Reward sources: where the samplers read rewards from.

Every ``*_many`` function of :mod:`mcquad.quadrature` reads the rewards of S
trajectories from a *reward source*.  Two kinds exist:

- **arrays** (:class:`ArraySource`, a TrajectorySet, a sequence of 1-D arrays,
  an (S, L) array): every reward is already known; the compiled kernels run
  over the concatenated rewards.
- **lazy** (:class:`CallbackSource`, or any object with ``lengths`` and
  ``values``): a reward is computed only when a sampler observes it.  The
  samplers then request exactly the points they charge, in batches (see
  :mod:`.lazy`), and return the same values and point counts as on the arrays
  holding the same rewards, bitwise.

The contract (:class:`RewardSource`):

- ``lengths``: (S,) int64, ``L_m >= 1`` samples of trajectory m (times ``i*dt``, ``i < L_m``);
- ``values(traj, idx) -> (k,) float64``: the rewards at the pairs
  ``(traj[k], idx[k])``, both (k,) int64 arrays, ``0 <= idx[k] < L_traj[k]``.

This module knows nothing of files: a TrajectorySet is read through its
``rewards`` and ``offsets`` attributes, like any object that has them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import BudgetExhausted, InvalidArgument


@runtime_checkable
class RewardSource(Protocol):
    """S reward trajectories, read pair by pair (see the module docstring)."""

    lengths: np.ndarray

    def values(self, traj: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(k,) float64 rewards at the pairs ``(traj[k], idx[k])``."""
        ...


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
    (flat) and ``.offsets`` (a TrajectorySet, an :class:`ArraySource`); an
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


class ArraySource:
    """A reward source over rewards already in memory.

    ``ArraySource(rewards)``: ``rewards`` a sequence of 1-D arrays, an (S, L)
    array, or any object with ``.rewards`` (flat) and ``.offsets`` (e.g. a
    TrajectorySet); ``ArraySource(flat, offsets)``: concatenated rewards and
    (S + 1,) offsets.  Attributes ``rewards`` (sum L_s,) float32|float64 and
    ``offsets`` (S + 1,) int64, so the samplers read it as arrays (compiled
    kernels, no per-pair calls).
    """

    def __init__(self, rewards, offsets=None):
        self.rewards, self.offsets = ragged(rewards, offsets)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def values(self, traj, idx) -> np.ndarray:
        t, i = check_pairs(self.lengths, traj, idx)
        return self.rewards[self.offsets[t] + i].astype(np.float64)

    def __repr__(self) -> str:
        return f"ArraySource(n={len(self)}, n_rewards={self.rewards.shape[0]})"


class CallbackSource:
    """A lazy reward source: ``fn(traj, idx)`` computes rewards only when a sampler observes them.

    lengths : (S,) int, ``L_m >= 1`` samples of each trajectory.
    fn : ``fn(traj (k,) int64, idx (k,) int64) -> (k,) rewards`` (anything convertible to
        float64); called once per request, only with pairs not evaluated before (each
        pair at most once: values are cached per trajectory, in an (L_m,) array
        allocated on the trajectory's first request).
    max_evaluations : int >= 0 or None.  A request that would make ``n_evaluations``
        exceed it raises :class:`~mcquad.errors.BudgetExhausted` before ``fn`` is
        called, so ``n_evaluations <= max_evaluations`` always.

    Attributes: ``n_evaluations`` (distinct pairs evaluated), ``n_calls`` (calls of ``fn``).
    """

    def __init__(self, lengths, fn, *, max_evaluations=None):
        if not callable(fn):
            raise InvalidArgument(f"fn must be callable, got {type(fn).__name__}")
        if max_evaluations is not None and (isinstance(max_evaluations, (bool, np.bool_))
                                            or not isinstance(max_evaluations, (int, np.integer))
                                            or max_evaluations < 0):
            raise InvalidArgument(f"max_evaluations must be an integer >= 0 or None, got {max_evaluations!r}")
        self.lengths = check_lengths(lengths)
        self.lengths.setflags(write=False)
        self.max_evaluations = None if max_evaluations is None else int(max_evaluations)
        self.n_evaluations = 0
        self.n_calls = 0
        self._fn = fn
        self._vals: list = [None] * len(self.lengths)
        self._known: list = [None] * len(self.lengths)

    def __len__(self) -> int:
        return len(self.lengths)

    def values(self, traj, idx) -> np.ndarray:
        t, i = check_pairs(self.lengths, traj, idx)
        pairs = list(zip(t.tolist(), i.tolist()))
        known = np.array([self._known[s] is not None and self._known[s][k] for s, k in pairs], dtype=bool)
        new = np.flatnonzero(~known)
        if new.size:
            # Distinct new pairs, in request order.
            key = t[new] * (int(self.lengths.max()) + 1) + i[new]
            _, first = np.unique(key, return_index=True)
            new = new[np.sort(first)]
            if self.max_evaluations is not None and self.n_evaluations + new.size > self.max_evaluations:
                raise BudgetExhausted(f"the reward source may evaluate at most {self.max_evaluations} "
                                      f"rewards; {self.n_evaluations} done and {new.size} more requested")
            tn, idn = t[new], i[new]
            out = self._fn(tn.copy(), idn.copy())
            self.n_calls += 1
            try:
                v = np.asarray(out, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise InvalidArgument(f"the reward function must return numbers: {e}") from None
            if v.shape != (new.size,):
                raise InvalidArgument(f"the reward function returned shape {v.shape} for {new.size} "
                                      f"requested rewards; expected ({new.size},)")
            for s in np.unique(tn).tolist():
                if self._vals[s] is None:
                    self._vals[s] = np.zeros(int(self.lengths[s]), np.float64)
                    self._known[s] = np.zeros(int(self.lengths[s]), bool)
                sel = tn == s
                self._vals[s][idn[sel]] = v[sel]
                self._known[s][idn[sel]] = True
            self.n_evaluations += new.size
        return np.array([self._vals[s][k] for s, k in pairs], dtype=np.float64)

    def __repr__(self) -> str:
        return f"CallbackSource(n={len(self)}, n_evaluations={self.n_evaluations}, n_calls={self.n_calls})"


def is_lazy(obj) -> bool:
    """True for a reward source the samplers must query pair by pair (not one backed by arrays)."""
    return (not (hasattr(obj, "rewards") and hasattr(obj, "offsets"))
            and hasattr(obj, "lengths") and callable(getattr(obj, "values", None)))
