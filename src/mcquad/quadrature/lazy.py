"""The samplers against a lazy reward source: only the points they charge are evaluated.

Each sampler is written here as a Python generator per (trajectory, parameter)
*task* that yields the indices it must observe next and reads their rewards
from a buffer once they are filled; :func:`_drive` advances all tasks in
lockstep and fetches every pending request of a round with **one**
``source.values`` call.  Batching follows what each algorithm allows:

- full, uniform (every step of a sweep), fixed: all pivots are known in advance,
  one request in all;
- adaptive: breadth first, one request per level of the bisection tree (the
  midpoints, or Simpson's quarter points, of every open interval of every
  trajectory and tolerance);
- global: one request per round, each trajectory's next pop (the two halves of
  its worst node: the next pop depends on their errors);
- causal: one request per round, each trajectory's next observation.

The decisions (split or accept, which node next, the next step) call the same
compiled primitives as the array kernels, so they are the same decisions.
The values are then computed by the array kernels themselves on the buffer of
observed rewards (NaN elsewhere): a kernel reads only its pivots, so it gives
the values and point counts of the array path bitwise; the counts are checked
against the points the tasks requested (a mismatch is a bug and raises).
"""

from __future__ import annotations

import heapq

import numpy as np

from ..errors import InvalidArgument
from .sources import check_lengths


class Observed:
    """Rewards read so far from ``source``: a ragged float64 buffer (NaN where unread) and a mask."""

    def __init__(self, source):
        self.source = source
        self.lengths = check_lengths(source.lengths, "source.lengths")
        self.offsets = np.zeros(len(self.lengths) + 1, np.int64)
        np.cumsum(self.lengths, out=self.offsets[1:])
        self.rewards = np.full(int(self.offsets[-1]), np.nan)
        self.known = np.zeros(int(self.offsets[-1]), bool)

    def __len__(self) -> int:
        return len(self.lengths)

    def trajectory(self, s: int) -> np.ndarray:
        """A view of trajectory s's buffer: filled in place by :meth:`fetch`."""
        return self.rewards[self.offsets[s]:self.offsets[s + 1]]

    def fetch(self, flat: np.ndarray) -> None:
        """Read the rewards at the flat buffer positions ``flat`` not read yet, in one request."""
        need = np.unique(flat)
        need = need[~self.known[need]]
        if need.size == 0:
            return
        traj = np.searchsorted(self.offsets, need, side="right") - 1
        idx = need - self.offsets[traj]
        v = np.asarray(self.source.values(traj, idx), dtype=np.float64)
        if v.shape != need.shape:
            raise InvalidArgument(f"the reward source returned shape {v.shape} for {need.size} requested rewards")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            k = int(bad[0])
            raise InvalidArgument(f"rewards must be finite (no NaN or inf), found {v[k]} "
                                  f"in trajectory {int(traj[k])} at index {int(idx[k])}")
        self.rewards[need] = v
        self.known[need] = True


def _drive(obs: Observed, tasks) -> list[int]:
    """Run ``tasks`` (pairs (trajectory s, generator)) in lockstep; return each task's distinct point count."""
    seen: list[list] = [[] for _ in tasks]
    pending = []
    for k, (s, g) in enumerate(tasks):
        pending.append((k, s, g))
    requests: dict[int, np.ndarray] = {}
    live = []
    for k, s, g in pending:
        try:
            requests[k] = np.asarray(next(g), np.int64)
            live.append((k, s, g))
        except StopIteration:
            pass
    while live:
        flat = [obs.offsets[s] + requests[k] for k, s, _ in live]
        for k, _, _ in live:
            seen[k].append(requests[k])
        obs.fetch(np.concatenate(flat))
        nxt = []
        for k, s, g in live:
            try:
                requests[k] = np.asarray(g.send(None), np.int64)
                nxt.append((k, s, g))
            except StopIteration:
                pass
        live = nxt
    return [int(np.unique(np.concatenate(p)).size) if p else 0 for p in seen]


def _check(counts, expected, values) -> None:
    exp = np.asarray(expected, np.int64).reshape(np.shape(counts))
    if not np.array_equal(counts, exp) or not np.all(np.isfinite(values)):
        raise RuntimeError("lazy sampler observed other points than the array kernel (a bug in mcquad)")


# -- point sets known in advance -------------------------------------------------------------------

def _once(pivots):
    yield pivots


def _uniform_pivots(L: int, h: int) -> np.ndarray:
    p = np.arange(0, L, h, dtype=np.int64)
    return p if p[-1] == L - 1 else np.append(p, np.int64(L - 1))


def full_many(obs: Observed, run):
    """``run(rewards, offsets)`` of the array path, after reading every reward."""
    _drive(obs, [(s, _once(np.arange(int(L)))) for s, L in enumerate(obs.lengths)])
    return run(obs.rewards, obs.offsets)


def uniform_many_hs(obs: Observed, hs, run):
    """Uniform for each h in ``hs``: ``run(rewards, offsets, h) -> (values (S,), counts (S,))``, stacked."""
    tasks = [(s, _once(_uniform_pivots(int(L), h))) for h in hs for s, L in enumerate(obs.lengths)]
    expected = _drive(obs, tasks)
    out = [run(obs.rewards, obs.offsets, h) for h in hs]
    values = np.array([v for v, _ in out]).reshape(len(hs), len(obs))
    counts = np.array([c for _, c in out], np.int64).reshape(len(hs), len(obs))
    _check(counts, expected, values)
    return values, counts


def fixed_many(obs: Observed, pivots: np.ndarray, run):
    """One schedule on every trajectory: ``run(rewards, offsets) -> (values, counts)``."""
    def clip(L):
        return np.concatenate([[0], pivots[(pivots > 0) & (pivots < L - 1)], [L - 1] if L > 1 else []])
    expected = _drive(obs, [(s, _once(clip(int(L)).astype(np.int64))) for s, L in enumerate(obs.lengths)])
    values, counts = run(obs.rewards, obs.offsets)
    _check(counts, expected, values)
    return values, counts


# -- adaptive: one level of the bisection tree per request -------------------------------------------

def _adaptive_task(r, tol, dt, gamma, split, points):
    """Breadth-first bisection of [0, L-1]; ``points(i, j)`` the indices evaluating [i, j] observes
    (empty: a leaf), ``split(r, i, j, t, dt, gamma)`` the rule's test (it reads only those points)."""
    L = r.shape[0]
    if L == 1:
        yield [0]
        return
    if tol == 0.0:
        yield np.arange(L)  # every interval splits down to single steps: every point
        return
    level = [(0, L - 1, tol)]
    first = [0, L - 1]
    while level:
        req = list(first)
        first = []
        nodes = []
        for i, j, t in level:
            p = points(i, j)
            if p is not None:
                req.extend(p)
                nodes.append((i, j, t))
            elif j - i > 1:
                req.extend(range(i + 1, j))  # a leaf that observes every sample in it
        if req:
            yield req
        level = []
        for i, j, t in nodes:
            if split(r, i, j, t, dt, gamma):
                c = (i + j) // 2
                level.append((i, c, t / 2))
                level.append((c, j, t / 2))


def adaptive_many(obs: Observed, tols, dt, gamma, split, points, run):
    """Adaptive for each tolerance: ``run(rewards, offsets) -> (values (T, S), counts (T, S))``."""
    tasks = [(s, _adaptive_task(obs.trajectory(s), float(t), dt, gamma, split, points))
             for t in tols for s in range(len(obs))]
    expected = _drive(obs, tasks)
    values, counts = run(obs.rewards, obs.offsets)
    _check(counts, expected, values)
    return values, counts


# -- global: each trajectory's next pop per request ------------------------------------------------------

def _global_task(r, tol, max_points, dt, gamma, simpson, evaluate, cost, points):
    L = r.shape[0]
    if L == 1:
        yield [0]
        return
    mp = min(max_points, L)
    last = L - 1
    n = 2
    first = [0, last]
    if simpson and last >= 2:
        first.append(last // 2)
        n = 3
    yield first
    dummy = np.empty(1, np.int64)
    heap: list = []
    esum = 0.0
    k = cost(last, simpson)
    if k <= mp - n:
        p = points(0, last, simpson)
        if p:
            yield p
        v, e, exact = evaluate(r, 0, last, dt, gamma, simpson, False, dummy, 0)
        n += k
        if not exact:
            heapq.heappush(heap, (-e, 0, last))
            esum = e
    # The kernel's heap orders by larger error, then leftmost: (-e, i) is the same strict order.
    while heap and n < mp and not (tol > 0.0 and esum <= tol):
        ne, i, j = heapq.heappop(heap)
        esum -= -ne
        c = (i + j) // 2
        full_split = cost(c - i, simpson) + cost(j - c, simpson) <= mp - n
        plan = []
        req = []
        m = n
        for a, b in ((i, c), (c, j)):
            kk = cost(b - a, simpson)
            if kk <= mp - m:
                req.extend(points(a, b, simpson))
                plan.append((a, b, kk))
                m += kk
        if req:
            yield req
        for a, b, kk in plan:
            v, ec, exact = evaluate(r, a, b, dt, gamma, simpson, False, dummy, 0)
            n += kk
            if not exact:
                heapq.heappush(heap, (-ec, a, b))
                esum += ec
        if not full_split:
            break


def global_many(obs: Observed, tol, max_points, dt, gamma, simpson, evaluate, cost, points, run):
    tasks = [(s, _global_task(obs.trajectory(s), tol, max_points, dt, gamma, simpson, evaluate, cost, points))
             for s in range(len(obs))]
    expected = _drive(obs, tasks)
    values, counts = run(obs.rewards, obs.offsets)
    _check(counts, expected, values)
    return values, counts


# -- causal: each trajectory's next observation per request ---------------------------------------------

def _causal_task(r, tol, dt, gamma, simpson, min_step, wr, divided, next_step):
    L = r.shape[0]
    yield [0]
    if L == 1:
        return
    last = L - 1
    T = last * dt
    p = 4 if simpson else 2
    period = 2 if simpson else 1
    ts = np.empty(5, np.int64)
    ys = np.empty(5, np.float64)
    d = np.empty(5, np.float64)
    tt = np.empty(5, np.float64)
    ts[0] = 0
    ys[0] = wr(r, 0, dt, gamma)
    k = 0
    t = 0
    ramp = True
    hf = float(min_step)
    step = min_step
    while t < last:
        nxt = min(t + step, last)
        yield [nxt]
        k += 1
        ts[k % 5] = nxt
        ys[k % 5] = wr(r, nxt, dt, gamma)
        t = nxt
        if k >= p and k % period == 0:
            TD = T * abs(divided(ts, ys, k, p, dt, d, tt))
            hf, ramp, step = next_step(TD, hf, ramp, tol, simpson, dt, min_step)


def causal_many(obs: Observed, tol, dt, gamma, simpson, min_step, wr, divided, next_step, run):
    tasks = [(s, _causal_task(obs.trajectory(s), tol, dt, gamma, simpson, min_step, wr, divided, next_step))
             for s in range(len(obs))]
    expected = _drive(obs, tasks)
    values, counts = run(obs.rewards, obs.offsets)
    _check(counts, expected, values)
    return values, counts
