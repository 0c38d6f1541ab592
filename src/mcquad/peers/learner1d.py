"""python-adaptive's ``Learner1D`` as a budgeted sampler of reward trajectories.

``Learner1D(f, bounds=(0, L-1), loss_per_interval=curvature_loss_function())`` chooses where to
sample a function of one real variable; here it samples the reward trajectory ``r[0..L-1]`` of
each start state, on mcquad's terms:

- **snapped to the reward grid**: each point the learner asks for, ``x``, is replaced by the
  nearest index strictly inside the observed interval that contains it (so it is a sample that
  exists and has not been observed), and the learner is told that index and its reward;
- **resolution floor of one grid step**: the loss of an interval between adjacent indices is 0,
  so the learner never asks inside it (curvature loss otherwise keeps such intervals in play);
- **distinct-index accounting**: the cost is the number of distinct indices observed, the two
  ends included; points are asked one at a time until ``max_points`` are observed or every
  interval is at the floor (all L samples observed);
- the value is the trapezoid over the observed indices (:func:`mcquad.quadrature.fixed`), with
  the discount weights ``gamma**(i*dt)``.

Returns ``(values (S,), n_points (S,))`` like mcquad's ``*_many`` samplers.  Needs the optional
dependency ``adaptive`` (extra ``adaptive``).
"""

from __future__ import annotations

import bisect

import numpy as np

from ..errors import InvalidArgument


def _loss(L: int):
    from adaptive.learner.learner1D import curvature_loss_function, uses_nth_neighbors

    curvature = curvature_loss_function()
    step = 1.0 / (L - 1)  # one grid step in the learner's scaled x (the bounds' width is 1)

    @uses_nth_neighbors(1)
    def loss(xs, ys):
        if xs[2] - xs[1] <= step * (1 + 1e-9):
            return 0.0
        return curvature(xs, ys)

    return loss


def learner1d_pivots(get, L: int, max_points: int) -> np.ndarray:
    """Sorted unique indices Learner1D observes on one trajectory of ``L`` samples.

    get : ``get(i) -> float``, the reward at index i (called once per distinct index).
    """
    try:
        from adaptive import Learner1D
    except ImportError:
        raise InvalidArgument("learner1d needs python-adaptive (pip install 'mcquad[adaptive]')") from None
    if L == 1:
        get(0)
        return np.zeros(1, np.int64)
    learner = Learner1D(lambda x: None, bounds=(0, L - 1), loss_per_interval=_loss(L))
    seen: list[int] = []
    while len(seen) < min(max_points, L):
        (x,), (gain,) = learner.ask(1, tell_pending=False)
        if len(seen) >= 2 and gain == 0:
            break  # every interval is at the resolution floor
        k = bisect.bisect_left(seen, x)
        if len(seen) < 2:
            i = int(round(x))
        else:
            lo, hi = seen[max(k - 1, 0)], seen[min(k, len(seen) - 1)]
            if hi - lo <= 1:
                break
            i = int(min(max(round(x), lo + 1), hi - 1))
        if i in seen:  # only while the bounds are being placed
            break
        learner.tell(float(i), float(get(i)))
        bisect.insort(seen, i)
    return np.asarray(seen, np.int64)


def learner1d_many(trajectories, max_points: int, *, dt: float = 1.0, gamma: float = 1.0):
    """Learner1D on S trajectories within ``max_points`` each: ``(values (S,) float64, n_points (S,) int64)``.

    trajectories : a sequence of 1-D reward arrays, a TrajectorySet, or a reward source
        (``lengths`` and ``values(traj, idx)``; each reward is then requested once, when observed).
    """
    from .. import quadrature as quad
    from ..quadrature.sources import is_lazy

    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 2:
        raise InvalidArgument(f"learner1d max_points must be an integer >= 2, got {max_points!r}")
    lazy = is_lazy(trajectories)
    if lazy:
        lengths = np.asarray(trajectories.lengths)
    else:
        trajectories = [np.asarray(r, np.float64) for r in trajectories]
        lengths = np.array([len(r) for r in trajectories])
    values = np.empty(len(lengths))
    counts = np.empty(len(lengths), np.int64)
    for s, L in enumerate(lengths.tolist()):
        seen = {}

        def get(i, s=s):
            if lazy:
                v = float(trajectories.values(np.array([s]), np.array([i]))[0])
            else:
                v = float(trajectories[s][i])
            seen[i] = v
            return v

        piv = learner1d_pivots(get, L, int(max_points))
        r = np.zeros(L)
        r[piv] = [seen[i] for i in piv.tolist()]
        values[s] = quad.fixed(r, piv, dt=dt, gamma=gamma).value
        counts[s] = len(piv)
    return values, counts
