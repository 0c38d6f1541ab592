"""Adaptive(tol) as a resumable state machine: the bisection's decisions, written once for every rule.

One function, :func:`machine`, walks the bisection tree of ``[0, L-1]`` (Algorithm 1, DESIGN.md
"Semantics") over explicit arrays, so that it can stop when it needs a reward it has not seen and
resume where it stopped once the reward is known (ask/tell, as python-adaptive's learners):

- **arrays** (every reward known, ``lazy=False``): the tree is walked depth first and left first
  with a stack of at most :data:`.kernels.STACK` intervals; finished values are folded as they
  come (:func:`.kernels.push_value`, the recursion's sum tree).  This is the batch loop of
  :func:`.compiled.adaptive_batch` and the single call of ``adaptive``.
- **a reward source** (``lazy=True``, ``known`` marks the rewards read): an interval whose points
  are not known yet is set aside and its points are *asked*; the walk goes on with the other open
  intervals and returns the asked points when none is left.  The caller (:mod:`.lazy`) fetches
  them for every trajectory at once (*tell*) and calls again.  So each call advances every open
  interval by one level: one request per level of the tree.  Leaves finish out of order; they
  are kept with their left end and depth and folded left to right at the end, the same sum
  tree, so the value is bitwise that of the array walk.

The state lives in the caller's arrays (``wi``, ``wf``: the stacks of :func:`.kernels.stacks`,
or larger ones for a reward source; ``li``, ``lv``: the leaves; ``stt``: the counters), so a
call may also stop with :data:`FULL` when an array is too small: the caller enlarges them
(:func:`grown`) and calls again.  Nothing is decided twice.

A rule enters through three pieces, dispatched on its ``code`` (:mod:`.compiled` lists the
codes): ``_need`` (the points testing an interval reads beyond its ends), ``_judge`` (leaf,
accepted or split, and the value), ``_emit`` (the pivots a finished interval adds).  A rule
without compiled kernels runs the same function as plain Python with those three pieces bound
to its own (:func:`python_machine`); it is slow, and gives the same decisions.
"""

from __future__ import annotations

import types

import numpy as np

from . import lazy, simpson, trapezoid
from .kernels import STACK, jit, pop, push, push_halves, push_value, wr

TRAPEZOID = 0
SIMPSON = 1
PYTHON = -2
"""The code under which :func:`python_machine` runs a rule without compiled kernels."""

FULL = -1
"""Returned by :func:`machine` when an array is too small: enlarge them with :func:`grown` and call again."""

LEAF, ACCEPT, SPLIT = 0, 1, 2

# stt: the machine's counters.
TOP, NWAIT, NLEAF, N, PHASE, NREQ = 0, 1, 2, 3, 4, 5
STATE = 6
START, WALK, DONE = 0, 1, 2


@jit
def _need(code, i, j, known, req, nreq):
    """Append to ``req[nreq:]`` the points testing [i, j] reads beyond its ends that are not known."""
    if code == SIMPSON:
        if j - i <= 4:
            for k in range(i + 1, j):
                if not known[k]:
                    req[nreq] = k
                    nreq += 1
            return nreq
        c = (i + j) // 2
        for k in ((i + c) // 2, c, (c + j) // 2):
            if not known[k]:
                req[nreq] = k
                nreq += 1
        return nreq
    if j - i > 1:
        c = (i + j) // 2
        if not known[c]:
            req[nreq] = c
            nreq += 1
    return nreq


@jit
def _judge(code, r, i, j, t, dt, gamma, mode, wf, top):
    """(kind, value) of the interval [i, j] at tolerance t, popped from column ``top`` of ``wf``.

    On SPLIT the children's rule data are written at ``top`` (right half) and ``top + 1`` (left)."""
    if code == SIMPSON:
        return simpson.judge(r, i, j, t, dt, gamma, mode)
    return trapezoid.judge(r, i, j, t, dt, gamma, mode, wf, top)


@jit
def _emit(code, i, j, kind, record, piv, n):
    """Count (and, when ``record``, write into ``piv[n:]``) the pivots a finished [i, j] adds; the new n."""
    if code == SIMPSON:
        return simpson.emit(i, j, kind, record, piv, n)
    return trapezoid.emit(i, j, kind, record, piv, n)


@jit
def machine(code, r, known, lazy, tol, dt, gamma, mode, record, piv, wi, wf, li, lv, stt, req):
    """Advance Adaptive(tol) on one trajectory ``r``; returns the number of points asked (0: finished).

    ``code`` the rule's code, ``mode`` the index of its accept mode; ``known`` (L,) bool (read only
    when ``lazy``); ``record``: write the sorted pivots into ``piv`` (L entries; arrays only).
    ``wi`` (4, cap) int64 and ``wf`` (5, cap) float64 stacks, ``li`` (2, lcap) int64 and ``lv``
    (lcap,) float64 leaves (used when ``lazy``), ``stt`` (STATE,) int64 counters, zero to start;
    ``req`` receives the points asked.  When finished, the value is ``wf[4, 0]`` and the point
    count ``stt[N]``.  Returns :data:`FULL` when an array must grow first.
    """
    L = r.shape[0]
    si, sj, sd, vd = wi[0], wi[1], wi[2], wi[3]
    st, sxi, sxj, sq, vs = wf[0], wf[1], wf[2], wf[3], wf[4]
    cap = si.shape[0]
    nreq = stt[NREQ]  # points asked before a FULL return of this round
    stt[NREQ] = 0
    if stt[PHASE] == START:
        if lazy:
            if req.shape[0] < (L if tol == 0.0 else 5):
                return FULL
            for k in (0, L - 1):
                if not known[k]:
                    req[nreq] = k
                    nreq += 1
            if tol == 0.0 and code == TRAPEZOID:
                for k in range(1, L - 1):
                    if not known[k]:
                        req[nreq] = k
                        nreq += 1
            elif L > 1:
                nreq = _need(code, 0, L - 1, known, req, nreq)
            if nreq:
                return nreq
        if record:
            piv[0] = 0
        if L == 1:
            vs[0] = 0.0
            stt[N] = 1
            stt[PHASE] = DONE
            return 0
        if tol == 0.0 and code == TRAPEZOID:
            # Every interval splits: the leaves summed over the tree, blocks unrolled.
            if record:
                for k in range(L):
                    piv[k] = k
            vs[0] = trapezoid.tree_sum(r, dt, gamma)
            stt[N] = L
            stt[PHASE] = DONE
            return 0
        st[0] = tol
        sxi[0] = wr(r, 0, dt, gamma)
        sxj[0] = wr(r, L - 1, dt, gamma)
        sq[0] = (L - 1) * dt * (sxi[0] + sxj[0]) / 2
        stt[TOP] = push(si, sj, sd, 0, 0, L - 1, 0)
        stt[N] = 1
        stt[PHASE] = WALK
    if stt[PHASE] == DONE:
        return 0
    top, nwait, nleaf, n = stt[TOP], stt[NWAIT], stt[NLEAF], stt[N]
    nv = 0
    while True:
        while top > 0:
            if lazy and (top + nwait + 2 > cap or nleaf + 1 > lv.shape[0] or nreq + 4 > req.shape[0]):
                stt[TOP], stt[NWAIT], stt[NLEAF], stt[N], stt[NREQ] = top, nwait, nleaf, n, nreq
                return FULL
            top, i, j, d = pop(si, sj, sd, top)
            t = st[top]
            if lazy:
                m = _need(code, i, j, known, req, nreq)
                if m > nreq:  # set aside at the far end of the stacks until its points are told
                    nreq = m
                    w = cap - 1 - nwait
                    si[w], sj[w], sd[w] = i, j, d
                    st[w], sxi[w], sxj[w], sq[w] = t, sxi[top], sxj[top], sq[top]
                    nwait += 1
                    continue
            kind, v = _judge(code, r, i, j, t, dt, gamma, mode, wf, top)
            if kind == SPLIT:
                st[top] = t / 2
                st[top + 1] = t / 2
                top = push_halves(si, sj, sd, top, i, (i + j) // 2, j, d)
                continue
            n = _emit(code, i, j, kind, record, piv, n)
            if lazy:
                li[0, nleaf] = i
                li[1, nleaf] = d
                lv[nleaf] = v
                nleaf += 1
            else:
                nv = push_value(vs, vd, nv, v, d)
        if nwait == 0:
            break
        for k in range(nwait):  # the intervals set aside are the open ones of the next call (a left shift:
            w = cap - nwait + k  # no entry is overwritten before it is read)
            si[k], sj[k], sd[k] = si[w], sj[w], sd[w]
            st[k], sxi[k], sxj[k], sq[k] = st[w], sxi[w], sxj[w], sq[w]
        top, nwait = nwait, 0
        if nreq:
            stt[TOP], stt[NWAIT], stt[NLEAF], stt[N] = top, nwait, nleaf, n
            return nreq
    if lazy:  # fold the leaves left to right: the sum tree of the depth-first walk
        order = np.argsort(li[0, :nleaf])
        for k in range(nleaf):
            nv = push_value(vs, vd, nv, lv[order[k]], li[1, order[k]])
    stt[TOP], stt[NWAIT], stt[NLEAF], stt[N] = 0, 0, nleaf, n
    stt[PHASE] = DONE
    return 0


def lazy_state(L: int, python: bool = False):
    """Fresh arrays ``(wi, wf, li, lv, stt, req)`` for a walk against a reward source (they grow as
    needed, :func:`grown`); a rule in Python gets a request buffer of L (its points are not bounded)."""
    return (np.empty((4, STACK), np.int64), np.empty((5, STACK), np.float64), np.empty((2, 64), np.int64),
            np.empty(64, np.float64), np.zeros(STATE, np.int64), np.empty(max(L, 64) if python else 64, np.int64))


def grown(wi, wf, li, lv, stt, req):
    """The machine arrays with twice the room, contents kept (the set-aside intervals stay at the far end)."""
    def stack(a):
        cap = a.shape[1]
        b = np.empty((a.shape[0], 2 * cap), a.dtype)
        b[:, :cap] = a  # open intervals, the fold's stack
        nwait = int(stt[NWAIT])
        if nwait:
            b[:, 2 * cap - nwait:] = a[:, cap - nwait:]
        return b

    li2 = np.empty((2, 2 * li.shape[1]), np.int64)
    li2[:, :li.shape[1]] = li
    lv2 = np.empty(2 * lv.shape[0], np.float64)
    lv2[:lv.shape[0]] = lv
    req2 = np.empty(2 * req.shape[0], np.int64)
    req2[:req.shape[0]] = req
    return stack(wi), stack(wf), li2, lv2, stt, req2


def python_machine(rule):
    """:func:`machine` as plain Python with the pieces of ``rule`` (a Rule without compiled kernels).

    Call it with ``code=PYTHON``; the rule's ``points``, ``split`` and ``accepted`` decide."""
    from .kernels import exact_trapezoid

    def need(code, i, j, known, req, nreq):
        p = rule.points(i, j)
        for k in (range(i + 1, j) if p is None else p):
            if not known[k]:
                req[nreq] = k
                nreq += 1
        return nreq

    def judge(code, r, i, j, t, dt, gamma, mode, wf, top):
        if rule.points(i, j) is None:
            return LEAF, float(exact_trapezoid(r, i, j, dt, gamma))
        if rule.split(r, i, j, t, dt, gamma):
            return SPLIT, 0.0
        return ACCEPT, float(rule.accepted(r, i, j, dt, gamma, mode))

    def emit(code, i, j, kind, record, piv, n):
        new = list(range(i + 1, j)) if kind == LEAF else sorted(rule.points(i, j))
        new.append(j)
        if record:
            piv[n:n + len(new)] = new
        return n + len(new)

    f = machine.py_func
    g = dict(f.__globals__, _need=need, _judge=judge, _emit=emit)
    return types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)



class Walk(lazy.Walk):
    """Adaptive(tol) on trajectory ``s`` of a reward source (:func:`.lazy.drive` advances it)."""

    def __init__(self, s, L, code, tol, mode, dt, gamma, run=machine):
        super().__init__(s)
        self.args = (code, tol, dt, gamma, mode)
        self.arrays = lazy_state(int(L), python=code == PYTHON)
        self.run = run

    def ask(self, r, known):
        code, tol, dt, gamma, mode = self.args
        while True:
            wi, wf, li, lv, stt, req = self.arrays
            k = self.run(code, r, known, True, tol, dt, gamma, mode, False, req, wi, wf, li, lv, stt, req)
            if k != FULL:
                break
            self.arrays = grown(*self.arrays)
        if k:
            return req[:k].copy()
        self.value, self.n_points = float(wf[4, 0]), int(stt[N])
        return None


def many(a, mode, shape):
    """Adaptive at every tolerance of ``a.tols`` against ``a.source`` (or, for a rule without compiled
    kernels, ``a.ragged`` too): ``(values, n_points)`` of ``shape`` (n_tol, S)."""
    obs = lazy.observed(a)
    code = PYTHON if a.rule.code is None else a.rule.code
    run = python_machine(a.rule) if a.rule.code is None else machine
    walks = [Walk(s, L, code, float(t), mode, a.dt, a.gamma, run) for t in a.tols for s, L in enumerate(obs.lengths)]
    return lazy.results(lazy.drive(obs, walks), shape)


def python_single(rule, r, tol, dt, gamma, mode):
    """(value, pivots) of Adaptive(tol) on one trajectory under a rule without compiled kernels."""
    L = r.shape[0]
    piv = np.empty(L, np.int64)
    wi, wf, li, lv, stt, req = lazy_state(L, python=True)
    python_machine(rule)(PYTHON, r, None, False, tol, dt, gamma, mode, True, piv, wi, wf, li, lv, stt, req)
    n = int(stt[N])
    return float(wf[4, 0]), piv[:n].copy()
