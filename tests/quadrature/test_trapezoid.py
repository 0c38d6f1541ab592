"""trapezoid.py: its local pieces against the reference's Q, the tree sum against G, and the contract its
Python-level point functions give the machines (the points each test and node observes)."""

import numpy as np
import pytest

from mcquad.quadrature import trapezoid as t
from mcquad.testing import reference as ref

RNG = np.random.default_rng(3)


@pytest.mark.parametrize("L", [1, 2, 3, 8, 9, 17, 100, 1001])
@pytest.mark.parametrize("dt,gamma", ref.SETTINGS)
def test_tree_sum_is_adaptive_at_tol_zero(L, dt, gamma):
    r = RNG.normal(size=L)
    assert t.tree_sum(r, dt, gamma) == ref.adaptive(r, 0.0, dt, gamma)[0]  # the same tree, bitwise
    assert t.tree_sum(r, dt, gamma) == pytest.approx(ref.full(r, dt, gamma), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("i,j", [(0, 2), (0, 3), (4, 11), (0, 40)])
def test_split_and_accepted_are_the_references_expressions(i, j):
    r = RNG.normal(size=41)
    dt, gamma, c = 0.5, 0.99, (i + j) // 2
    qij, qic, qcj = (ref.Q(r, a, b, dt, gamma) for a, b in [(i, j), (i, c), (c, j)])
    d = abs(qij - qic - qcj)
    assert t.split(r, i, j, d * 0.999, dt, gamma) and not t.split(r, i, j, d * 1.001 + 1e-300, dt, gamma)
    assert t.split(r, i, j, 0.0, dt, gamma)  # tol 0 always splits (the module docstring)
    assert t.accepted(r, i, j, dt, gamma, 0) == qic + qcj and t.accepted(r, i, j, dt, gamma, 1) == qij
    assert t.coarse(r, i, j, dt, gamma) == qij


def test_the_points_each_piece_observes():
    assert t.points(3, 4) is None and t.points(3, 5) == [4] and t.points(0, 9) == [4]
    assert t.node_points(3, 4) == [] and t.node_points(0, 9) == [4] and t.root_points(100) == []
    for m in range(6):
        assert t.node_cost(m) == len(t.node_points(0, m))
    r = RNG.normal(size=10)
    piv = np.zeros(4, np.int64)
    value, err, exact = t.node(r, 0, 9, 1.0, 1.0, True, piv, 1)
    assert piv[1] == 4 and not exact and err == abs(ref.Q(r, 0, 9, 1.0, 1.0) - value)
    assert t.node(r, 0, 2, 1.0, 1.0, False, piv, 0)[1:] == (0.0, True)


@pytest.mark.parametrize("L,h", [(1, 1), (2, 5), (10, 3), (10, 9), (100, 7)])
def test_uniform_returns_the_reference_pivots(L, h):
    r = RNG.normal(size=L).astype(np.float32)  # float32 rewards, float64 arithmetic
    value, piv = t.uniform(r, h, 1.0, 0.9)
    want, want_piv = ref.uniform(r, h, 1.0, 0.9)
    assert piv.tolist() == want_piv and value == want and t.uniform_core(r, h, 1.0, 0.9) == (want, len(want_piv))
