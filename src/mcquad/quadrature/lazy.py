"""Every sampler, written once over a rule's local pieces, reading rewards on demand.

Each sampler is a Python generator per (trajectory, parameter) *task*: it
yields the indices it must observe next, reads their rewards from a buffer
once they are filled, and returns its value.  :func:`_drive` advances all
tasks in lockstep and fetches every pending request of a round with **one**
``source.values`` call.  Batching follows what each algorithm allows:

- uniform (every step of a sweep), fixed, full: all pivots are known in
  advance, one request in all;
- adaptive: breadth first, one request per level of the bisection tree (the
  points of every open interval of every trajectory and tolerance);
- global: one request per round, each trajectory's next pop (the halves of its
  worst node: the next pop depends on their errors);
- causal: one request per round, each trajectory's next observation.

The tasks call the rule's pieces (:mod:`.rules`) with the same expressions
and in the same order as the compiled kernels (the adaptive value is folded
bottom up over the bisection tree, the recursion's sum tree; global sums its
leaves left to right), so they make the same decisions and, for the compiled
rules, give the same values bitwise.

Two uses (:func:`run`):

- a **lazy reward source** with a compiled rule: the tasks decide which points
  to observe; the values then come from the compiled kernels run on the
  buffer of observed rewards (NaN elsewhere).  A kernel reads only its
  pivots, so it gives the array path's values and counts by construction; its
  counts are checked against the points the tasks requested;
- a rule without compiled kernels (``code=None``), on arrays or a lazy source:
  the tasks' own values and pivots are the result.
"""

from __future__ import annotations

import heapq

import numpy as np

from ..errors import InvalidArgument
from .kernels import exact_trapezoid, trapezoid_over, uniform_pivots, wr
from .sources import check_lengths


class Observed:
    """Rewards read so far from ``source``: a ragged float64 buffer (NaN where unread) and a mask."""

    def __init__(self, source=None, *, rewards=None, offsets=None):
        self.source = source
        if source is None:  # every reward known: arrays
            self.offsets = offsets
            self.lengths = np.diff(offsets)
            self.rewards = np.asarray(rewards, np.float64)
            self.known = None
            return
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
        if self.known is None:
            return
        need = np.unique(flat)
        need = need[~self.known[need]]
        if need.size == 0:
            return
        traj = np.searchsorted(self.offsets, need, side="right") - 1
        idx = need - self.offsets[traj]
        v = np.asarray(self.source.values(traj, idx), dtype=np.float64)
        if v.shape != need.shape:
            raise InvalidArgument(f"the reward source returned shape {v.shape} for {need.size} "
                                  "requested rewards")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            k = int(bad[0])
            raise InvalidArgument(f"rewards must be finite (no NaN or inf), found {v[k]} "
                                  f"in trajectory {int(traj[k])} at index {int(idx[k])}")
        self.rewards[need] = v
        self.known[need] = True


def _drive(obs: Observed, tasks) -> tuple[list, list]:
    """Run ``tasks``, (trajectory s, generator) pairs, in lockstep: (pivots, value) of each."""
    seen: list[list] = [[] for _ in tasks]
    values = [0.0] * len(tasks)
    live = []

    def step(k, s, g, send):
        try:
            live.append((k, s, g, np.asarray(g.send(None) if send else next(g), np.int64)))
        except StopIteration as stop:
            values[k] = stop.value

    for k, (s, g) in enumerate(tasks):
        step(k, s, g, False)
    while live:
        batch, live[:] = list(live), []
        for k, _, _, req in batch:
            seen[k].append(req)
        obs.fetch(np.concatenate([obs.offsets[s] + req for _, s, _, req in batch]))
        for k, s, g, _ in batch:
            step(k, s, g, True)
    pivots = [np.unique(np.concatenate(p)) if p else np.zeros(0, np.int64) for p in seen]
    return pivots, values


def run(a, make_tasks, kernel, shape=None):
    """A batch sampler call: ``a`` the validated arguments (``a.ragged`` or ``a.source``, ``a.rule``),
    ``make_tasks(obs)`` its tasks, ``kernel(rewards, offsets) -> (values, counts)`` its compiled form.

    Returns ``(values, counts)`` of shape ``shape`` (default (S,)); see the module docstring.
    """
    if a.rule.code is not None and a.source is None:
        return kernel(a.ragged.rewards, a.ragged.offsets)
    if a.source is not None:
        obs = Observed(a.source)
    else:
        obs = Observed(rewards=a.ragged.rewards, offsets=a.ragged.offsets)
    shape = (len(obs),) if shape is None else shape
    pivots, vals = _drive(obs, make_tasks(obs))
    expected = np.array([len(p) for p in pivots], np.int64).reshape(shape)
    if a.rule.code is None:
        return np.array(vals, np.float64).reshape(shape), expected
    values, counts = kernel(obs.rewards, obs.offsets)
    if not np.array_equal(counts, expected) or not np.all(np.isfinite(values)):
        raise RuntimeError("lazy sampler observed other points than the array kernel (a bug in mcquad)")
    return values, counts


def generic_single(rewards, make_tasks):
    """(value, pivots) of a one-trajectory call under a rule without compiled kernels."""
    r = np.asarray(rewards)
    obs = Observed(rewards=r, offsets=np.array([0, r.shape[0]], np.int64))
    pivots, vals = _drive(obs, make_tasks(obs))
    return vals[0], pivots[0]


# -- point sets known in advance ------------------------------------------------------------------

def _composite_task(r, pivots, rule, dt, gamma):
    yield pivots
    return rule.composite(r, pivots, pivots.shape[0], dt, gamma)


def _full_task(r, dt, gamma):
    piv = np.arange(r.shape[0], dtype=np.int64)
    yield piv
    return trapezoid_over(r, piv, piv.shape[0], dt, gamma)


def full_tasks(obs, dt, gamma):
    return [(s, _full_task(obs.trajectory(s), dt, gamma)) for s in range(len(obs))]


def uniform_tasks(obs, rule, hs, dt, gamma):
    return [(s, _composite_task(obs.trajectory(s), uniform_pivots(int(L), h), rule, dt, gamma))
            for h in hs for s, L in enumerate(obs.lengths)]


def clip_schedule(pivots: np.ndarray, L: int) -> np.ndarray:
    """A schedule's pivots on a trajectory of length L: 0, the entries in (0, L-1), L-1."""
    inner = pivots[(pivots > 0) & (pivots < L - 1)]
    return np.concatenate([[0], inner, [L - 1] if L > 1 else []]).astype(np.int64)


def fixed_tasks(obs, rule, pivots, dt, gamma):
    return [(s, _composite_task(obs.trajectory(s), clip_schedule(pivots, int(L)), rule, dt, gamma))
            for s, L in enumerate(obs.lengths)]


# -- adaptive: one level of the bisection tree per request ------------------------------------------

def _adaptive_task(r, tol, rule, mode, dt, gamma):
    """Breadth-first bisection of [0, L-1]; the value folded bottom up (the recursion's sum tree)."""
    L = r.shape[0]
    if L == 1:
        yield [0]
        return 0.0
    # Nodes: (i, j, t, children); value[k] once known.
    nodes = [(0, L - 1, tol)]
    kids: list = [None]
    value = [0.0]
    level = [0]
    first = [0, L - 1]
    while level:
        req = list(first)
        first = []
        for k in level:
            i, j, _ = nodes[k]
            p = rule.points(i, j)
            req.extend(range(i + 1, j) if p is None else p)
        if req:
            yield req
        nxt = []
        for k in level:
            i, j, t = nodes[k]
            if rule.points(i, j) is None:
                value[k] = exact_trapezoid(r, i, j, dt, gamma)
            elif rule.split(r, i, j, t, dt, gamma):
                c = (i + j) // 2
                kids[k] = (len(nodes), len(nodes) + 1)
                nodes += [(i, c, t / 2), (c, j, t / 2)]
                kids += [None, None]
                value += [0.0, 0.0]
                nxt += list(kids[k])
            else:
                value[k] = rule.accepted(r, i, j, dt, gamma, mode)
        level = nxt
    for k in range(len(nodes) - 1, -1, -1):  # children come after their parent
        if kids[k] is not None:
            value[k] = value[kids[k][0]] + value[kids[k][1]]
    return value[0]


def adaptive_tasks(obs, rule, tols, mode, dt, gamma):
    return [(s, _adaptive_task(obs.trajectory(s), float(t), rule, mode, dt, gamma))
            for t in tols for s in range(len(obs))]


# -- global: each trajectory's next pop per request ----------------------------------------------------

def _global_task(r, rule, tol, max_points, dt, gamma):
    L = r.shape[0]
    if L == 1:
        yield [0]
        return 0.0
    mp = min(max_points, L)
    last = L - 1
    first = [0, last] + list(rule.root_points(L))
    n = len(first)
    yield first
    dummy = np.empty(1, np.int64)
    heap: list = []  # (-error, i, j, value): larger error first, then leftmost, as the kernel's heap
    leaves: list = []  # (i, value)
    esum = 0.0
    p = rule.node_points(0, last)
    if len(p) <= mp - n:
        if p:
            yield p
        v, e, exact = rule.node(r, 0, last, dt, gamma, False, dummy, 0)
        n += len(p)
        if exact:
            leaves.append((0, v))
        else:
            heapq.heappush(heap, (-e, 0, last, v))
            esum = e
    else:
        leaves.append((0, rule.coarse(r, 0, last, dt, gamma)))
    while heap and n < mp and not (tol > 0.0 and esum <= tol):
        ne, i, j, _ = heapq.heappop(heap)
        esum -= -ne
        c = (i + j) // 2
        halves = [(i, c, rule.node_points(i, c)), (c, j, rule.node_points(c, j))]
        full_split = len(halves[0][2]) + len(halves[1][2]) <= mp - n
        req = []
        m = n
        for a, b, pts in halves:
            if len(pts) <= mp - m:
                req.extend(pts)
                m += len(pts)
        if req:
            yield req
        for a, b, pts in halves:
            if len(pts) <= mp - n:
                v, ec, exact = rule.node(r, a, b, dt, gamma, False, dummy, 0)
                n += len(pts)
                if exact:
                    leaves.append((a, v))
                else:
                    heapq.heappush(heap, (-ec, a, b, v))
                    esum += ec
            else:
                leaves.append((a, rule.coarse(r, a, b, dt, gamma)))
        if not full_split:
            break
    leaves += [(i, v) for _, i, _, v in heap]
    s = 0.0
    for _, v in sorted(leaves):
        s += v
    return s


def global_tasks(obs, rule, tol, max_points, dt, gamma):
    return [(s, _global_task(obs.trajectory(s), rule, tol, max_points, dt, gamma)) for s in range(len(obs))]


# -- causal: each trajectory's next observation per request -------------------------------------------

def _causal_task(r, rule, tol, dt, gamma, min_step, divided, next_step):
    L = r.shape[0]
    yield [0]
    if L == 1:
        return 0.0
    last = L - 1
    T = last * dt
    p = rule.order
    ts = np.empty(5, np.int64)
    ys = np.empty(5, np.float64)
    d = np.empty(5, np.float64)
    tt = np.empty(5, np.float64)
    piv = [0]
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
        piv.append(nxt)
        t = nxt
        if k >= p and k % rule.panel == 0:
            TD = T * abs(divided(ts, ys, k, p, dt, d, tt))
            hf, ramp, step = next_step(TD, hf, ramp, tol, p, rule.error_constant, dt, min_step)
    pv = np.array(piv, np.int64)
    return rule.composite(r, pv, pv.shape[0], dt, gamma)


def causal_tasks(obs, rule, tol, dt, gamma, min_step, divided, next_step):
    return [(s, _causal_task(obs.trajectory(s), rule, tol, dt, gamma, min_step, divided, next_step))
            for s in range(len(obs))]
