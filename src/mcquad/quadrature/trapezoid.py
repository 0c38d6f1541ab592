"""The trapezoid rule: Numba kernels for Uniform(h) (Algorithm 2) and Adaptive(tol) (Algorithm 1).

Semantics are DESIGN.md "Semantics", on index intervals of one trajectory
``r[0..L-1]`` sampled at ``t_i = i*dt`` with weights ``w_i = gamma**(i*dt)``::

    Q(a, b) = (b - a) * dt * (w_a r_a + w_b r_b) / 2

The adaptive kernel replaces the recursion of Algorithm 1 by an explicit
stack, visiting intervals in the same depth-first, left-first order.  It sums
the pieces in the order the recursion does (``Adaptive(i,c) + Adaptive(c,j)``,
see :func:`_push_value`) and evaluates every expression in the same order as
the obvious recursive reference in the tests, so values are bitwise equal to
it, not just close.  All arithmetic is float64, whatever the reward dtype.

One decision the DESIGN leaves implicit: with the strict test
``|Q(i,j) - Q(i,c) - Q(c,j)| > tol`` alone, ``tol = 0`` would accept any
interval whose three estimates agree exactly (a constant signal, say) and
would not visit every point.  The DESIGN also states that ``tol = 0`` visits
every point and equals G; so an interval is split when the test holds *or*
when its tolerance is 0.  Any ``tol > 0`` follows the strict test as printed.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

from .rules import Rule, register_rule

# Bisection depth is at most ceil(log2(L)) <= 63; a depth-first stack holds at
# most one pending right half per level plus the current pair.
_STACK = 130

_jit = numba.njit(cache=True, nogil=True)


@intrinsic
def _prefetch(typingctx, arr, idx):
    """Hint the CPU to fetch ``arr[idx]`` into cache (``llvm.prefetch``; no effect on results).

    Adaptive traversal reads one sample per node at an address that depends on
    the previous decision, so on sets larger than the cache every node waits for
    memory; fetching both children's midpoints early overlaps those waits
    (measured 10-40% faster on float32 sets of 40-400 MB, ~500 points each).
    """
    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0i8")
        # (address, read, high temporal locality, data cache)
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return numba.types.void(arr, idx), codegen


@_jit
def _wr(r, i, dt, gamma):
    """w_i * r_i in float64 (gamma == 1 skips pow: 1.0 * x == x exactly)."""
    x = np.float64(r[i])
    if gamma == 1.0:
        return x
    return gamma ** (i * dt) * x


@_jit
def _uniform_core(r, h, dt, gamma):
    """Trapezoid over pivots 0, h, 2h, ..., L-1 (last interval possibly shorter); a running sum."""
    last = r.shape[0] - 1
    s = 0.0
    a = 0
    wa = _wr(r, 0, dt, gamma)
    while a < last:
        b = min(a + h, last)
        wb = _wr(r, b, dt, gamma)
        s += (b - a) * dt * (wa + wb) / 2
        a = b
        wa = wb
    return s


@_jit
def _uniform_count(L, h):
    """len(pivots) of Uniform(h): the multiples of h below L, plus L-1 when it is not one."""
    n = (L - 1) // h + 1
    if (L - 1) % h != 0:
        n += 1
    return n


@_jit
def _push_value(vs, vd, nv, v, d):
    """Push the finished value ``v`` of a node at depth ``d``; fold completed sibling pairs.

    Depth-first, left-first traversal finishes a left sibling before its right
    sibling starts, so two adjacent entries of equal depth are always the two
    halves of one parent: replace them by left + right at depth - 1.  This
    reproduces the recursion's sum tree exactly.  Returns the new stack size.
    """
    vs[nv] = v
    vd[nv] = d
    nv += 1
    while nv >= 2 and vd[nv - 1] == vd[nv - 2]:
        vs[nv - 2] = vs[nv - 2] + vs[nv - 1]
        vd[nv - 2] -= 1
        nv -= 1
    return nv


@numba.njit(inline="always")
def _t2(q, o):
    return q[o] + q[o + 1]


@numba.njit(inline="always")
def _t3(q, o):
    return q[o] + (q[o + 1] + q[o + 2])


@numba.njit(inline="always")
def _t4(q, o):
    return (q[o] + q[o + 1]) + (q[o + 2] + q[o + 3])


@_jit
def _tree_sum(r, dt, gamma):
    """Adaptive(tol=0): every interval splits, so the value is the leaves Q(k, k+1)
    summed over the bisection tree of [0, L-1].  Blocks of <= 8 leaves are
    unrolled in the same tree order (a block of n splits into n//2 and n - n//2)."""
    L = r.shape[0]
    if L == 1:
        return 0.0
    si = np.empty(_STACK, np.int64)
    sj = np.empty(_STACK, np.int64)
    sd = np.empty(_STACK, np.int64)
    vs = np.empty(_STACK, np.float64)
    vd = np.empty(_STACK, np.int64)
    q = np.empty(8, np.float64)
    nv = 0
    si[0] = 0
    sj[0] = L - 1
    sd[0] = 0
    top = 1
    while top > 0:
        top -= 1
        i = si[top]
        j = sj[top]
        d = sd[top]
        n = j - i
        if n > 8:
            c = (i + j) // 2
            si[top] = c
            sj[top] = j
            sd[top] = d + 1
            si[top + 1] = i
            sj[top + 1] = c
            sd[top + 1] = d + 1
            top += 2
            continue
        xa = _wr(r, i, dt, gamma)
        for k in range(n):
            xb = _wr(r, i + k + 1, dt, gamma)
            q[k] = 1 * dt * (xa + xb) / 2
            xa = xb
        if n == 1:
            v = q[0]
        elif n == 2:
            v = _t2(q, 0)
        elif n == 3:
            v = _t3(q, 0)
        elif n == 4:
            v = _t4(q, 0)
        elif n == 5:
            v = _t2(q, 0) + _t3(q, 2)
        elif n == 6:
            v = _t3(q, 0) + _t3(q, 3)
        elif n == 7:
            v = _t3(q, 0) + _t4(q, 3)
        else:
            v = _t4(q, 0) + _t4(q, 4)
        nv = _push_value(vs, vd, nv, v, d)
    return vs[0]


def _workspace():
    """Stacks for :func:`_adaptive_core`, allocated once per trajectory, reused across tolerances."""
    return np.empty((4, _STACK), np.int64), np.empty((5, _STACK), np.float64)


_workspace_jit = _jit(_workspace)


@_jit
def _adaptive_core(r, tol, dt, gamma, coarse, record, piv, wi, wf):
    """Algorithm 1 on one trajectory.  Returns (value, n_points); when ``record``,
    writes the sorted pivots into ``piv[:n_points]`` (``piv`` must hold L entries).
    ``wi``, ``wf``: workspace from :func:`_workspace`.

    Each stack entry carries its endpoints' weighted rewards and its Q, computed
    by the parent with the very same expression, so a node reads one sample
    (its midpoint) and evaluates one pow at most.  Leaves (intervals returned
    without splitting) come out left to right, so emitting each leaf's new
    points (its midpoint if it was an accepted split candidate, then its right
    end) after the initial 0 yields the pivots already sorted and unique.
    """
    L = r.shape[0]
    if record:
        piv[0] = 0
    if L == 1:
        return 0.0, 1
    if tol == 0.0:
        if record:
            for k in range(L):
                piv[k] = k
        return _tree_sum(r, dt, gamma), L
    si, sj, sd, vd = wi[0], wi[1], wi[2], wi[3]
    st, sxi, sxj, sq, vs = wf[0], wf[1], wf[2], wf[3], wf[4]
    nv = 0
    n = 1
    si[0] = 0
    sj[0] = L - 1
    sd[0] = 0
    st[0] = tol
    sxi[0] = _wr(r, 0, dt, gamma)
    sxj[0] = _wr(r, L - 1, dt, gamma)
    sq[0] = (L - 1) * dt * (sxi[0] + sxj[0]) / 2
    top = 1
    while top > 0:
        top -= 1
        i = si[top]
        j = sj[top]
        d = sd[top]
        t = st[top]
        xi = sxi[top]
        xj = sxj[top]
        qij = sq[top]
        if j - i <= 1:
            v = qij
            if record:
                piv[n] = j
            n += 1
        else:
            c = (i + j) // 2
            _prefetch(r, (i + c) // 2)
            _prefetch(r, (c + j) // 2)
            xc = _wr(r, c, dt, gamma)
            qic = (c - i) * dt * (xi + xc) / 2
            qcj = (j - c) * dt * (xc + xj) / 2
            if abs(qij - qic - qcj) > t or t == 0.0:
                # Right half below the left one: the left half is processed first.
                si[top] = c
                sj[top] = j
                sd[top] = d + 1
                st[top] = t / 2
                sxi[top] = xc
                sxj[top] = xj
                sq[top] = qcj
                k = top + 1
                si[k] = i
                sj[k] = c
                sd[k] = d + 1
                st[k] = t / 2
                sxi[k] = xi
                sxj[k] = xc
                sq[k] = qic
                top += 2
                continue
            v = qij if coarse else qic + qcj
            if record:
                piv[n] = c
                piv[n + 1] = j
            n += 2
        nv = _push_value(vs, vd, nv, v, d)
    return vs[0], n


@_jit
def _split(r, i, j, t, dt, gamma):
    """The adaptive kernel's test on [i, j] (j - i >= 2) at tolerance t, with its expressions."""
    c = (i + j) // 2
    xi = _wr(r, i, dt, gamma)
    xj = _wr(r, j, dt, gamma)
    xc = _wr(r, c, dt, gamma)
    qij = (j - i) * dt * (xi + xj) / 2
    qic = (c - i) * dt * (xi + xc) / 2
    qcj = (j - c) * dt * (xc + xj) / 2
    return abs(qij - qic - qcj) > t or t == 0.0


def _points(i, j):
    return [(i + j) // 2] if j - i > 1 else None


# The serial and parallel loops over trajectories are separate functions (not one
# function jitted twice) so that each has its own on-disk cache entry.  Each
# trajectory is computed by the same serial code either way: bitwise identical.
@_jit
def _uniform_many_serial(rewards, offsets, h, dt, gamma):
    S = offsets.shape[0] - 1
    values = np.empty(S, np.float64)
    counts = np.empty(S, np.int64)
    for s in range(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s] = _uniform_core(r, h, dt, gamma)
        counts[s] = _uniform_count(r.shape[0], h)
    return values, counts


@numba.njit(cache=True, nogil=True, parallel=True)
def _uniform_many_parallel(rewards, offsets, h, dt, gamma):
    S = offsets.shape[0] - 1
    values = np.empty(S, np.float64)
    counts = np.empty(S, np.int64)
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        values[s] = _uniform_core(r, h, dt, gamma)
        counts[s] = _uniform_count(r.shape[0], h)
    return values, counts


@_jit
def _adaptive_many_serial(rewards, offsets, tols, dt, gamma, coarse):
    S = offsets.shape[0] - 1
    T = tols.shape[0]
    values = np.empty((T, S), np.float64)
    counts = np.empty((T, S), np.int64)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in range(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        wi, wf = _workspace_jit()
        for k in range(T):
            values[k, s], counts[k, s] = _adaptive_core(r, tols[k], dt, gamma, coarse, False, dummy, wi, wf)
    return values, counts


@numba.njit(cache=True, nogil=True, parallel=True)
def _adaptive_many_parallel(rewards, offsets, tols, dt, gamma, coarse):
    S = offsets.shape[0] - 1
    T = tols.shape[0]
    values = np.empty((T, S), np.float64)
    counts = np.empty((T, S), np.int64)
    dummy = np.empty(1, np.int64)  # never written: record is False
    for s in numba.prange(S):
        r = rewards[offsets[s]:offsets[s + 1]]
        wi, wf = _workspace_jit()
        for k in range(T):
            values[k, s], counts[k, s] = _adaptive_core(r, tols[k], dt, gamma, coarse, False, dummy, wi, wf)
    return values, counts


# -- the Rule's Python-level kernels (arguments already validated) -------------------------------

def uniform(r, h, dt, gamma):
    L = r.shape[0]
    pivots = np.arange(0, L, h, dtype=np.int64)
    if pivots[-1] != L - 1:
        pivots = np.append(pivots, np.int64(L - 1))
    return float(_uniform_core(r, h, dt, gamma)), pivots


def uniform_many(rewards, offsets, h, dt, gamma, parallel):
    kernel = _uniform_many_parallel if parallel else _uniform_many_serial
    return kernel(rewards, offsets, h, dt, gamma)


_ALL = np.arange(0, dtype=np.int64)


def _all_pivots(L):
    """A read-only view of arange(L), shared: tol = 0 needs no fresh L-sized array per call."""
    global _ALL
    if L > _ALL.shape[0]:
        if L > 1 << 24:
            return np.arange(L, dtype=np.int64)
        _ALL = np.arange(max(L, 2 * _ALL.shape[0]), dtype=np.int64)
        _ALL.setflags(write=False)
    return _ALL[:L]


def adaptive(r, tol, dt, gamma, accept):
    L = r.shape[0]
    if tol == 0.0:
        # Every point is a pivot: skip the pivot buffer and the split tests.
        return float(_tree_sum(r, dt, gamma)), _all_pivots(L)
    piv = np.empty(L, np.int64)
    value, n = _adaptive_core(r, tol, dt, gamma, accept == "coarse", True, piv, *_workspace())
    # Copy a short prefix so a result does not pin an L-sized buffer.
    return float(value), (piv[:n].copy() if 2 * n < L else piv[:n])


def adaptive_many(rewards, offsets, tols, dt, gamma, accept, parallel):
    kernel = _adaptive_many_parallel if parallel else _adaptive_many_serial
    return kernel(rewards, offsets, tols, dt, gamma, accept == "coarse")


TRAPEZOID = register_rule(Rule(
    name="trapezoid",
    uniform=uniform,
    uniform_many=uniform_many,
    adaptive=adaptive,
    adaptive_many=adaptive_many,
    accept_modes=("fine", "coarse"),
    split=_split,
    points=_points,
    description="trapezoid rule; adaptive bisection with the strict |Q(i,j) - Q(i,c) - Q(c,j)| > tol test",
))
