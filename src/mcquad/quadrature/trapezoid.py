"""The trapezoid rule: Numba kernels for Uniform(h) (Algorithm 2) and Adaptive(tol) (Algorithm 1).

Semantics are DESIGN.md "Semantics", on index intervals of one trajectory
``r[0..L-1]`` sampled at ``t_i = i*dt`` with weights ``w_i = gamma**(i*dt)``::

    Q(a, b) = (b - a) * dt * (w_a r_a + w_b r_b) / 2

The adaptive kernel replaces the recursion of Algorithm 1 by an explicit
stack, visiting intervals in the same depth-first, left-first order.  It sums
the pieces in the order the recursion does (``Adaptive(i,c) + Adaptive(c,j)``,
see :func:`.kernels.push_value`) and evaluates every expression in the same order as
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

from .kernels import jit, pop, push, push_halves, push_value, stacks, trapezoid_over, uniform_count, wr

ACCEPT_MODES = ("fine", "coarse")


@intrinsic
def _prefetch(typingctx, arr, idx):
    """Hint the CPU to fetch ``arr[idx]`` into cache (``llvm.prefetch``; no effect on results).

    Adaptive traversal reads one sample per node at an address that depends on
    the previous decision, so on sets larger than the cache every node waits for
    memory; fetching both children's midpoints early overlaps those waits
    (measured in benchmarks/README.md).
    """
    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0i8")
        # (address, read, high temporal locality, data cache)
        flags = [ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)]
        builder.call(fn, [builder.bitcast(ptr, i8p)] + flags)
        return context.get_dummy_value()

    return numba.types.void(arr, idx), codegen


@jit
def _uniform_core(r, h, dt, gamma):
    """Trapezoid over pivots 0, h, 2h, ..., L-1 (last interval possibly shorter); a running sum."""
    last = r.shape[0] - 1
    s = 0.0
    a = 0
    wa = wr(r, 0, dt, gamma)
    while a < last:
        b = min(a + h, last)
        wb = wr(r, b, dt, gamma)
        s += (b - a) * dt * (wa + wb) / 2
        a = b
        wa = wb
    return s


@numba.njit(inline="always")
def _t2(q, o):
    return q[o] + q[o + 1]


@numba.njit(inline="always")
def _t3(q, o):
    return q[o] + (q[o + 1] + q[o + 2])


@numba.njit(inline="always")
def _t4(q, o):
    return (q[o] + q[o + 1]) + (q[o + 2] + q[o + 3])


@jit
def tree_sum(r, dt, gamma):
    """Adaptive(tol=0): every interval splits, so the value is the leaves Q(k, k+1)
    summed over the bisection tree of [0, L-1].  Blocks of <= 8 leaves are
    unrolled in the same tree order (a block of n splits into n//2 and n - n//2)."""
    L = r.shape[0]
    if L == 1:
        return 0.0
    wi, wf = stacks()
    si, sj, sd, vd = wi[0], wi[1], wi[2], wi[3]
    vs = wf[0]
    q = np.empty(8, np.float64)
    nv = 0
    top = push(si, sj, sd, 0, 0, L - 1, 0)
    while top > 0:
        top, i, j, d = pop(si, sj, sd, top)
        n = j - i
        if n > 8:
            top = push_halves(si, sj, sd, top, i, (i + j) // 2, j, d)
            continue
        xa = wr(r, i, dt, gamma)
        for k in range(n):
            xb = wr(r, i + k + 1, dt, gamma)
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
        nv = push_value(vs, vd, nv, v, d)
    return vs[0]


@jit
def judge(r, i, j, t, dt, gamma, mode, wf, top):
    """Adaptive: (kind, value) of the interval [i, j] popped from column ``top`` of the stacks ``wf``
    (rows: tolerance, w_i r_i, w_j r_j, Q(i, j), computed by its parent with the very same
    expressions, so an interval reads one sample, its midpoint, and evaluates one pow at most).

    kind 0: a unit interval, value Q(i, j); 1: accepted, Q(i,c) + Q(c,j) (``mode`` 0, "fine") or
    Q(i, j) (1, "coarse"); 2: split, the halves' rows written at ``top`` (right) and ``top + 1`` (left).
    """
    sxi, sxj, sq = wf[1], wf[2], wf[3]
    xi = sxi[top]
    xj = sxj[top]
    qij = sq[top]
    if j - i <= 1:
        return 0, qij
    c = (i + j) // 2
    _prefetch(r, (i + c) // 2)
    _prefetch(r, (c + j) // 2)
    xc = wr(r, c, dt, gamma)
    qic = (c - i) * dt * (xi + xc) / 2
    qcj = (j - c) * dt * (xc + xj) / 2
    if abs(qij - qic - qcj) > t or t == 0.0:
        # Right half below the left one: the left half is processed first.
        sxi[top] = xc
        sxj[top] = xj
        sq[top] = qcj
        sxi[top + 1] = xi
        sxj[top + 1] = xc
        sq[top + 1] = qic
        return 2, 0.0
    return 1, (qij if mode == 1 else qic + qcj)


@jit
def emit(i, j, kind, record, piv, n):
    """Adaptive: the pivots a finished [i, j] adds after those left of it: j, or (accepted) c and j.

    Leaves finish left to right in the depth-first walk, so the pivots come out sorted and unique."""
    if kind == 0:
        if record:
            piv[n] = j
        return n + 1
    if record:
        piv[n] = (i + j) // 2
        piv[n + 1] = j
    return n + 2


@jit
def split(r, i, j, t, dt, gamma):
    """The adaptive kernel's test on [i, j] (j - i >= 2) at tolerance t, with its expressions."""
    c = (i + j) // 2
    xi = wr(r, i, dt, gamma)
    xj = wr(r, j, dt, gamma)
    xc = wr(r, c, dt, gamma)
    qij = (j - i) * dt * (xi + xj) / 2
    qic = (c - i) * dt * (xi + xc) / 2
    qcj = (j - c) * dt * (xc + xj) / 2
    return abs(qij - qic - qcj) > t or t == 0.0


def points(i, j):
    """Adaptive: the index [i, j]'s test observes beyond its ends, or None for a leaf (j - i <= 1)."""
    return [(i + j) // 2] if j - i > 1 else None


@jit
def accepted(r, i, j, dt, gamma, mode):
    """Adaptive: the value of an accepted interval [i, j] (j - i >= 2): Q(i,c) + Q(c,j) (fine),
    Q(i,j) (coarse)."""
    c = (i + j) // 2
    xi = wr(r, i, dt, gamma)
    xj = wr(r, j, dt, gamma)
    if mode == 1:
        return (j - i) * dt * (xi + xj) / 2
    xc = wr(r, c, dt, gamma)
    return (c - i) * dt * (xi + xc) / 2 + (j - c) * dt * (xc + xj) / 2


def node_points(i, j):
    """Global: the indices evaluating node [i, j] observes beyond its ends."""
    return [(i + j) // 2] if j - i > 1 else []


def root_points(L):
    """Global: the indices observed before the root is evaluated, besides 0 and L-1."""
    return []


@jit
def uniform_core(r, h, dt, gamma):
    """Uniform(h) on one trajectory: (value, n_points), no pivots built."""
    return _uniform_core(r, h, dt, gamma), uniform_count(r.shape[0], h)


@jit
def node(r, i, j, dt, gamma, record, piv, n):
    """Global adaptive: evaluate node [i, j] (its ends observed): observe c = (i+j)//2 (into piv[n] when
    record); (value Q(i,c) + Q(c,j), error |Q(i,j) - value|, exact: j - i <= 2)."""
    m = j - i
    if m <= 1:
        return (j - i) * dt * (wr(r, i, dt, gamma) + wr(r, j, dt, gamma)) / 2, 0.0, True
    c = (i + j) // 2
    if record:
        piv[n] = c
    xi = wr(r, i, dt, gamma)
    xc = wr(r, c, dt, gamma)
    xj = wr(r, j, dt, gamma)
    fine = (c - i) * dt * (xi + xc) / 2 + (j - c) * dt * (xc + xj) / 2
    if m == 2:
        return fine, 0.0, True
    return fine, abs((j - i) * dt * (xi + xj) / 2 - fine), False


@jit
def node_cost(m):
    """Points that evaluating a node of length m observes (its ends are observed)."""
    return 0 if m <= 1 else 1


@jit
def coarse(r, i, j, dt, gamma):
    """A node's value from its ends alone: Q(i, j)."""
    return (j - i) * dt * (wr(r, i, dt, gamma) + wr(r, j, dt, gamma)) / 2


composite = trapezoid_over


# -- the Rule's Python-level kernels (arguments already validated) -------------------------------

def uniform(r, h, dt, gamma):
    L = r.shape[0]
    pivots = np.arange(0, L, h, dtype=np.int64)
    if pivots[-1] != L - 1:
        pivots = np.append(pivots, np.int64(L - 1))
    return float(_uniform_core(r, h, dt, gamma)), pivots
