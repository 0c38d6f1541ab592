"""Compiled primitives shared by every rule and sampler (one home for each).

Index conventions are DESIGN.md "Semantics": one trajectory ``r[0..L-1]``
sampled at ``t_i = i*dt``, weights ``w_i = gamma**(i*dt)``; all arithmetic is
float64 whatever the reward dtype.  The samplers' bitwise guarantees rest on
these functions being the only place where a weighted reward, a trapezoid
panel or a sum tree is computed.
"""

from __future__ import annotations

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)
"""The decorator of every serial kernel (compiled once, cached on disk, releases the GIL)."""

jit_parallel = numba.njit(cache=True, nogil=True, parallel=True)
"""The decorator of the batch loops that run over trajectories with ``numba.prange``."""

# Bisection depth is at most ceil(log2(L)) <= 63; a depth-first stack holds at
# most one pending right half per level plus the current pair.
STACK = 130


def use_parallel(parallel) -> bool:
    """Whether a batch call runs its prange loop: only when asked and more than one Numba thread exists.

    Serial by default: on a shared machine, or inside the workers of a process pool, a
    parallel loop whose threads get descheduled is far slower than the serial one
    (benchmarks/README.md).  Results are bitwise identical either way: each trajectory is
    computed by the same serial code.
    """
    return bool(parallel) and numba.get_num_threads() > 1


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
