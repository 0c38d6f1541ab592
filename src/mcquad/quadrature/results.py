"""What the samplers return: :class:`QuadResult` for one trajectory, :class:`Batch` for S of them.

Both are NamedTuples, so they unpack (``value, n_points, pivots = q.adaptive(r, tol)``,
``values, n_points = q.adaptive_many(ts, tol)``) and name their fields.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class _QuadResult(NamedTuple):
    value: float
    n_points: int
    pivots: np.ndarray


class QuadResult(_QuadResult):
    """The outcome of one quadrature of one trajectory.

    value : float, the estimated integral of ``w(t) r(t)`` over ``[0, (L-1)*dt]``.
    n_points : int, observations charged against the budget, ``== len(pivots)``.
    pivots : (n_points,) int64, sorted unique indices observed; includes 0 and L-1 (read only).
    """

    __slots__ = ()

    def __new__(cls, value, n_points, pivots):
        pivots.setflags(write=False)
        return super().__new__(cls, value, n_points, pivots)

    def __repr__(self) -> str:
        return f"QuadResult(value={self.value!r}, n_points={self.n_points})"


class Batch(NamedTuple):
    """The outcome of a batch sampler over S trajectories (and, for the sweep forms, n parameters).

    values : (S,) or (n, S) float64, each trajectory's estimated return.
    n_points : (S,) or (n, S) int64, the observations each was charged.
    """

    values: np.ndarray
    n_points: np.ndarray
