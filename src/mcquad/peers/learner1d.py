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


class _Run:
    """Learner1D on one trajectory of ``L`` samples, one snapped index at a time."""

    def __init__(self, L: int, max_points: int):
        from adaptive import Learner1D

        self.L, self.max_points, self.seen = L, min(max_points, L), []
        self.learner = (
            Learner1D(lambda x: None, bounds=(0, L - 1), loss_per_interval=_loss(L)) if L > 1 else None
        )

    def ask(self) -> int | None:
        """The next index to observe, or None when done."""
        seen = self.seen
        if self.learner is None:
            return None if seen else 0
        if len(seen) >= self.max_points:
            return None
        (x,), (gain,) = self.learner.ask(1, tell_pending=False)
        if len(seen) < 2:  # the bounds, first
            return int(round(x))
        if gain == 0:
            return None  # every interval is at the resolution floor
        k = bisect.bisect_left(seen, x)
        lo, hi = seen[max(k - 1, 0)], seen[min(k, len(seen) - 1)]
        if hi - lo <= 1:
            return None
        return int(min(max(round(x), lo + 1), hi - 1))

    def tell(self, i: int, value: float) -> None:
        if self.learner is not None:
            self.learner.tell(float(i), value)
        bisect.insort(self.seen, i)


def learner1d_many(trajectories, max_points: int, *, dt: float = 1.0, gamma: float = 1.0):
    """Learner1D on S trajectories within ``max_points`` each: ``(values (S,) float64, n_points (S,) int64)``.

    trajectories : a sequence of 1-D reward arrays, a TrajectorySet, or a reward source
        (``lengths`` and ``values(traj, idx)``).  The S learners run in lock-step: each round
        fetches the next index of every unfinished trajectory with one ``values`` call, so a
        lazy source evaluates each observed reward once, in batches of up to S.
    """
    from .. import quadrature as quad
    from ..quadrature.sources import ArraySource, is_lazy

    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 2:
        raise InvalidArgument(f"learner1d max_points must be an integer >= 2, got {max_points!r}")
    try:
        import adaptive  # noqa: F401
    except ImportError:
        raise InvalidArgument("learner1d needs python-adaptive (pip install 'mcquad[adaptive]')") from None
    source = trajectories if is_lazy(trajectories) else ArraySource(trajectories)
    lengths = np.asarray(source.lengths).tolist()
    runs = [_Run(L, int(max_points)) for L in lengths]
    observed = [dict() for _ in runs]
    live = list(range(len(runs)))
    while live:
        asks = [(s, runs[s].ask()) for s in live]
        asks = [(s, i) for s, i in asks if i is not None]
        if not asks:
            break
        traj = np.array([s for s, _ in asks], np.int64)
        idx = np.array([i for _, i in asks], np.int64)
        for s, i, v in zip(traj.tolist(), idx.tolist(), source.values(traj, idx).tolist()):
            runs[s].tell(i, v)
            observed[s][i] = v
        live = traj.tolist()
    values = np.empty(len(runs))
    counts = np.empty(len(runs), np.int64)
    for s, run in enumerate(runs):
        piv = np.asarray(run.seen, np.int64)
        r = np.zeros(run.L)
        r[piv] = [observed[s][i] for i in run.seen]
        values[s] = quad.fixed(r, piv, dt=dt, gamma=gamma).value
        counts[s] = len(piv)
    return values, counts
