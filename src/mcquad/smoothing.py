"""Reward smoothing: a least-squares polynomial per trajectory in warped time.

The paper's authors smoothed each MuJoCo reward trajectory by a polynomial in
the warped time ``x = 1 - base**(-t/scale)`` (``t`` in fine steps, ``base =
1.3``, ``scale = 10000``), of degree 7 for Swimmer and Hopper and 5 for Ant and
HalfCheetah (:data:`SMOOTHING_DEGREE`); InvertedDoublePendulum stays raw.

The fit is numerically stable: ``x`` is mapped to [-1, 1], the basis is the
Legendre polynomials there, and the projection uses a QR factorisation of that
basis (never the normal equations), so degree 7 over 50,000 points is accurate
to rounding.  Trajectories of equal length share one factorisation and are
projected together as a matrix product.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre

from .errors import InvalidArgument
from .trajectories import TrajectorySet

#: Degree of the smoothing polynomial per env, as the paper's authors ran it
#: (None: rewards used raw).
SMOOTHING_DEGREE = {"InvertedDoublePendulum": None, "Swimmer": 7, "Hopper": 7, "Ant": 5, "HalfCheetah": 5}

_BLOCK = 1 << 22  # samples projected per matrix product, bounds the temporary memory


def warped_time(length: int, *, scale: float = 10000.0, base: float = 1.3) -> np.ndarray:
    """(length,) warped times ``x_t = 1 - base**(-t/scale)`` for ``t = 0 .. length-1`` fine steps."""
    t = np.arange(length, dtype=np.float64)
    return -np.expm1(-t * (np.log(base) / scale))


MAX_DEGREE = 32  # the basis is (L, degree + 1): a higher degree only adds memory and rounding


def _check(rewards, offsets, degree, scale, base):
    rewards = np.asarray(rewards)
    offsets = np.asarray(offsets)
    if rewards.ndim != 1 or rewards.dtype.kind != "f":
        raise InvalidArgument("rewards must be a 1-D float array")
    if (offsets.ndim != 1 or offsets.dtype.kind not in "iu" or len(offsets) < 1 or offsets[0] != 0
            or offsets[-1] != len(rewards) or np.any(np.diff(offsets) < 1)):
        raise InvalidArgument("offsets must be increasing integers from 0 to len(rewards)")
    if (isinstance(degree, bool) or not isinstance(degree, (int, np.integer))
            or not 0 <= degree <= MAX_DEGREE):
        raise InvalidArgument(f"degree must be an integer in [0, {MAX_DEGREE}], got {degree!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise InvalidArgument(f"scale must be a positive number of fine steps, got {scale!r}")
    if not (np.isfinite(base) and base > 1):
        raise InvalidArgument(f"base must be a number > 1, got {base!r}")
    return rewards, offsets.astype(np.int64)


def _basis(length: int, degree: int, scale: float, base: float) -> np.ndarray:
    """(length, k) orthonormal columns spanning the polynomials of degree < k in x, k = min(degree, length-1) + 1."""
    k = min(degree, length - 1) + 1
    if length == 1:
        return np.ones((1, 1))
    x = warped_time(length, scale=scale, base=base)
    u = 2.0 * x / x[-1] - 1.0
    q, _ = np.linalg.qr(legendre.legvander(u, k - 1))
    return q


def smooth_polynomial(rewards, offsets, degree: int, *, scale: float = 10000.0, base: float = 1.3) -> np.ndarray:
    """Least-squares polynomial fit of each trajectory in warped time.

    Parameters
    ----------
    rewards : (sum L_s,) float array, trajectories concatenated (as ``TrajectorySet.rewards``).
    offsets : (S + 1,) int array, trajectory s is ``rewards[offsets[s]:offsets[s+1]]``.
    degree : polynomial degree (a trajectory with ``L <= degree`` points is
        fitted with degree ``L - 1``, i.e. returned as it is).
    scale, base : the warp ``x = 1 - base**(-t/scale)``, ``t = 0 .. L-1`` in fine steps.

    Returns
    -------
    (sum L_s,) array of the fitted values at every sample, of the dtype of
    ``rewards`` (computed in float64).  Non-finite rewards make their
    trajectory's fit non-finite.
    """
    rewards, offsets = _check(rewards, offsets, degree, scale, base)
    out = np.empty(len(rewards), dtype=rewards.dtype)
    lengths = np.diff(offsets)
    for length in np.unique(lengths):
        length = int(length)
        group = np.flatnonzero(lengths == length)
        q = _basis(length, int(degree), float(scale), float(base))
        per_block = max(1, _BLOCK // length)
        for first in range(0, len(group), per_block):
            rows = group[first:first + per_block]
            y = np.empty((len(rows), length))
            for j, s in enumerate(rows):
                y[j] = rewards[offsets[s]:offsets[s + 1]]
            fitted = (y @ q) @ q.T
            for j, s in enumerate(rows):
                out[offsets[s]:offsets[s + 1]] = fitted[j]
    return out


def smooth_set(ts: TrajectorySet, degree: int, *, scale: float = 10000.0, base: float = 1.3) -> TrajectorySet:
    """A new TrajectorySet with every trajectory replaced by its polynomial fit.

    Time ``t`` is the sample index (fine steps for MuJoCo sets).  The fit is
    recorded in ``meta["smoothing"]`` as ``{"kind": "polynomial", "degree": d,
    "warp": "1 - 1.3**(-t/10000)"}``; offsets, seeds and dtype are kept.
    """
    if not isinstance(ts, TrajectorySet):
        raise InvalidArgument(f"ts must be a TrajectorySet, got {type(ts).__name__}")
    _check(ts.rewards[:0], np.zeros(1, np.int64), degree, scale, base)
    warp = f"1 - {base:g}**(-t/{scale:g})"
    meta = {"smoothing": {"kind": "polynomial", "degree": int(degree), "warp": warp}}
    return ts.map_rewards(lambda r, o: smooth_polynomial(r, o, degree, scale=scale, base=base), meta)
