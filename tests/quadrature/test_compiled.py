"""compiled.py: the dispatch on Rule.code reaches each built-in rule's own kernels, the batch loops equal
the single calls, and the two registered rules carry the constants the samplers rely on."""

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.quadrature import compiled, simpson, trapezoid
from mcquad.quadrature.bisection import SIMPSON, TRAPEZOID
from mcquad.testing import reference as ref

RNG = np.random.default_rng(11)
R = RNG.normal(size=41)
MODULES = {TRAPEZOID: trapezoid, SIMPSON: simpson}


@pytest.mark.parametrize("code", [TRAPEZOID, SIMPSON])
def test_dispatch_reaches_the_rules_own_kernels(code):
    mod = MODULES[code]
    piv = np.array([0, 3, 4, 9, 17, 40], np.int64)
    assert compiled.composite(code, R, piv, len(piv), 0.5, 0.99) == mod.composite(R, piv, len(piv), 0.5, 0.99)
    assert compiled.uniform_core(code, R, 6, 0.5, 0.99) == mod.uniform_core(R, 6, 0.5, 0.99)
    for i, j in [(0, 1), (0, 2), (3, 7), (0, 40), (5, 30)]:
        out_a, out_b = np.zeros(8, np.int64), np.zeros(8, np.int64)
        assert compiled.node(code, R, i, j, 0.5, 0.99, True, out_a, 0) == mod.node(R, i, j, 0.5, 0.99, True, out_b, 0)
        assert np.array_equal(out_a, out_b)
        assert compiled.coarse(code, R, i, j, 0.5, 0.99) == mod.coarse(R, i, j, 0.5, 0.99)
        assert compiled.node_cost(code, j - i) == mod.node_cost(j - i) == len(q.get_rule(
            "simpson" if code == SIMPSON else "trapezoid").node_points(i, j))


def test_composites_equal_the_references():
    piv = [0, 3, 4, 9, 17, 40]
    p = np.array(piv, np.int64)
    want = sum(ref.Q(R, a, b, 0.5, 0.99) for a, b in zip(piv[:-1], piv[1:]))
    assert compiled.composite(TRAPEZOID, R, p, len(p), 0.5, 0.99) == pytest.approx(want, rel=1e-14)
    assert compiled.composite(SIMPSON, R, p, len(p), 0.5, 0.99) == pytest.approx(
        ref.composite_simpson(R, piv, 0.5, 0.99), rel=1e-14)


@pytest.mark.parametrize("code,rule", [(TRAPEZOID, "trapezoid"), (SIMPSON, "simpson")])
@pytest.mark.parametrize("parallel", [False, True])
def test_batch_loops_equal_the_single_calls(code, rule, parallel):
    ts = [RNG.normal(size=n) for n in (1, 2, 5, 64, 301)]
    rewards = np.concatenate(ts)
    offsets = np.cumsum([0] + [len(t) for t in ts]).astype(np.int64)
    v, n = compiled.uniform_batch(code, rewards, offsets, 7, 1.0, 0.9, parallel)
    assert v.tolist() == [q.uniform(t, 7, rule=rule, gamma=0.9).value for t in ts]
    assert n.tolist() == [q.uniform(t, 7, rule=rule, gamma=0.9).n_points for t in ts]
    tols = np.array([0.0, 1e-2, 1.0])
    for mode, accept in enumerate(("fine", "coarse")):
        v, n = compiled.adaptive_batch(code, rewards, offsets, tols, 1.0, 0.9, mode, parallel)
        for k, tol in enumerate(tols):
            single = [q.adaptive(t, tol, rule=rule, accept=accept, gamma=0.9) for t in ts]
            assert v[k].tolist() == [s.value for s in single] and n[k].tolist() == [s.n_points for s in single]


def test_the_registered_rules_carry_their_error_models():
    t, s = q.get_rule("trapezoid"), q.get_rule("simpson")
    assert (t.code, t.order, t.error_constant, t.panel, t.min_points) == (TRAPEZOID, 2, 12.0, 1, 2)
    assert (s.code, s.order, s.error_constant, s.panel, s.min_points) == (SIMPSON, 4, 180.0, 2, 3)
    assert t is compiled.TRAPEZOID_RULE and s is compiled.SIMPSON_RULE
