"""Compiled primitives shared by every rule and sampler (one home for each).

Index conventions are DESIGN.md "Semantics": one trajectory ``r[0..L-1]``
sampled at ``t_i = i*dt``, weights ``w_i = gamma**(i*dt)``; all arithmetic is
float64 whatever the reward dtype.  The samplers' bitwise guarantees rest on
these functions being the only place where a weighted reward, a trapezoid
panel or a sum tree is computed.
"""

from __future__ import annotations

import functools
import types

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)
"""The decorator of every serial kernel (compiled once, cached on disk, releases the GIL)."""

jit_parallel = numba.njit(cache=True, nogil=True, parallel=True)
"""The decorator of the parallel copy of a :class:`batch_loop`."""

# Bisection depth is at most ceil(log2(L)) <= 63; a depth-first stack holds at
# most one pending right half per level plus the current pair.
STACK = 130


@jit
def stacks():
    """Depth-first bisection stacks: (4, STACK) int64 and (5, STACK) float64 rows.

    Each sampler names the rows it uses (interval ends, depth, value depth; tolerance,
    end values, panel value, value stack).  Allocated once per trajectory and reused
    across tolerances by the batch loops."""
    return np.empty((4, STACK), np.int64), np.empty((5, STACK), np.float64)


@numba.njit(inline="always")
def push(si, sj, sd, top, i, j, d):
    """Push the interval [i, j] at depth d onto a depth-first stack; returns the new top."""
    si[top] = i
    sj[top] = j
    sd[top] = d
    return top + 1


@numba.njit(inline="always")
def pop(si, sj, sd, top):
    """(new top, i, j, d) of the interval on top of a depth-first stack."""
    top -= 1
    return top, si[top], sj[top], sd[top]


@numba.njit(inline="always")
def push_halves(si, sj, sd, top, i, c, j, d):
    """Push [c, j] then [i, c] one level below depth d; returns the new top.

    The left half ends on top, so it is processed first and the leaves of a depth-first
    bisection come out left to right."""
    return push(si, sj, sd, push(si, sj, sd, top, c, j, d + 1), i, c, d + 1)


def use_parallel(parallel) -> bool:
    """Whether a batch call runs its prange loop: only when asked and more than one Numba thread exists.

    Serial by default: on a shared machine, or inside the workers of a process pool, a
    parallel loop whose threads get descheduled is far slower than the serial one
    (benchmarks/README.md).  Results are bitwise identical either way: each trajectory is
    computed by the same serial code.
    """
    return bool(parallel) and numba.get_num_threads() > 1


def _renamed(f, suffix: str):
    """A copy of the Python function ``f`` whose qualified name ends in ``suffix``.

    Numba names a cached function's files after its module, qualified name and first
    line, so two compilations of one function with other options would share (and
    overwrite) one cache entry; a renamed copy has its own."""
    g = types.FunctionType(f.__code__, f.__globals__, f"{f.__name__}_{suffix}", f.__defaults__, f.__closure__)
    g.__qualname__ = f"{f.__qualname__}_{suffix}"
    g.__module__, g.__doc__ = f.__module__, f.__doc__
    return g


class batch_loop:
    """A loop over a batch of trajectories, written once with ``numba.prange``, compiled twice.

    Decorate the loop; ``loop(*args, parallel=False)`` runs the serial copy (where
    ``prange`` is ``range``) or, when :func:`use_parallel` allows, the parallel one.
    Each copy has its own on-disk cache entry.  Every trajectory is computed by the
    same serial code in either copy, so the results are bitwise identical; the loop
    body must therefore write only to per-trajectory slots of its outputs and
    allocate its scratch arrays inside the loop.
    """

    def __init__(self, f):
        self.serial = jit(_renamed(f, "serial"))
        self.parallel = jit_parallel(_renamed(f, "parallel"))
        functools.update_wrapper(self, f)

    def __call__(self, *args, parallel=False):
        return (self.parallel if use_parallel(parallel) else self.serial)(*args)


@jit
def batch_outputs(offsets):
    """(S, values (S,) float64, n_points (S,) int64) for the S = len(offsets) - 1 trajectories of a batch."""
    S = offsets.shape[0] - 1
    return S, np.empty(S, np.float64), np.empty(S, np.int64)


@jit
def wr(r, i, dt, gamma):
    """w_i * r_i in float64 (gamma == 1 skips pow: 1.0 * x == x exactly)."""
    x = np.float64(r[i])
    if gamma == 1.0:
        return x
    return gamma ** (i * dt) * x


@jit
def uniform_count(L, h):
    """len(pivots) of Uniform(h): the multiples of h below L, plus L-1 when it is not one."""
    n = (L - 1) // h + 1
    if (L - 1) % h != 0:
        n += 1
    return n


@jit
def uniform_pivots(L, h):
    """(uniform_count(L, h),) int64 pivots of Uniform(h): 0, h, 2h, ..., and L-1."""
    n = uniform_count(L, h)
    piv = np.empty(n, np.int64)
    for k in range(n):
        piv[k] = min(k * h, L - 1)
    return piv


@jit
def push_value(vs, vd, nv, v, d):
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


@jit
def exact_trapezoid(r, i, j, dt, gamma):
    """The trapezoid over every sample of [i, j], left to right: the interval's exact share of G."""
    s = 0.0
    xa = wr(r, i, dt, gamma)
    for k in range(i + 1, j + 1):
        xb = wr(r, k, dt, gamma)
        s += dt * (xa + xb) / 2
        xa = xb
    return s


@jit
def trapezoid_over(r, piv, n, dt, gamma):
    """The trapezoid over the first ``n`` entries of ``piv`` (sorted indices), summed left to right."""
    s = 0.0
    a = piv[0]
    wa = wr(r, a, dt, gamma)
    for k in range(1, n):
        b = piv[k]
        wb = wr(r, b, dt, gamma)
        s += (b - a) * dt * (wa + wb) / 2
        a = b
        wa = wb
    return s


# -- the max-heap of intervals of the global samplers (error, leftmost first) --------------------

@jit
def heap_before(e1, i1, e2, i2):
    """Heap order: larger error first, then the leftmost interval (a strict total order)."""
    return e1 > e2 or (e1 == e2 and i1 < i2)


@numba.njit(inline="always")
def _heap_set(he, hi, hj, hv, k, e, i, j, v):
    he[k] = e
    hi[k] = i
    hj[k] = j
    hv[k] = v


@jit
def heap_push(he, hi, hj, hv, size, e, i, j, v):
    k = size
    while k > 0:
        p = (k - 1) // 2
        if not heap_before(e, i, he[p], hi[p]):
            break
        _heap_set(he, hi, hj, hv, k, he[p], hi[p], hj[p], hv[p])
        k = p
    _heap_set(he, hi, hj, hv, k, e, i, j, v)
    return size + 1


@jit
def heap_pop(he, hi, hj, hv, size):
    """Remove the top entry (the caller has read it); returns the new size."""
    size -= 1
    e, i, j, v = he[size], hi[size], hj[size], hv[size]
    k = 0
    while True:
        a = 2 * k + 1
        if a >= size:
            break
        b = a + 1
        if b < size and heap_before(he[b], hi[b], he[a], hi[a]):
            a = b
        if not heap_before(he[a], hi[a], e, i):
            break
        _heap_set(he, hi, hj, hv, k, he[a], hi[a], hj[a], hv[a])
        k = a
    if size > 0:
        _heap_set(he, hi, hj, hv, k, e, i, j, v)
    return size
