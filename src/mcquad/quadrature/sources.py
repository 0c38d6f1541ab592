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

Their arguments are checked in :mod:`.validate`, like every sampler's.  This module knows
nothing of files: a TrajectorySet is read through its ``rewards`` and ``offsets`` attributes,
like any object that has them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import BudgetExhausted, InvalidArgument
from .validate import callback_args, check_lengths, check_pairs, is_lazy, ragged

__all__ = ["RewardSource", "ArraySource", "CallbackSource", "is_lazy"]  # is_lazy: defined with the checks


@runtime_checkable
class RewardSource(Protocol):
    """S reward trajectories, read pair by pair (see the module docstring)."""

    lengths: np.ndarray

    def values(self, traj: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(k,) float64 rewards at the pairs ``(traj[k], idx[k])``."""
        ...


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
        self.max_evaluations = callback_args(fn, max_evaluations)
        self.lengths = check_lengths(lengths)
        self.lengths.setflags(write=False)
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
