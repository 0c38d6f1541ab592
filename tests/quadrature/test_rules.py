"""Rules: every sampler works with every registered rule, through the pieces a Rule supplies."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.errors import InvalidArgument


def _signals():
    rng = np.random.default_rng(5)
    t = np.arange(600)
    return [
        np.array([2.0]),
        np.array([1.0, 3.0]),
        rng.normal(size=5),
        np.sin(t / 30.0) + 0.02 * rng.normal(size=600),
        np.where(t[:301] < 150, 0.0, 2.0),
        np.cumsum(rng.normal(size=97)).astype(np.float32),
    ]


def _calls(rule, accept):
    """Every sampler, single and batch forms, as (name, single(r), many(trajectories))."""
    return [
        (
            "uniform",
            lambda r: q.uniform(r, 7, rule=rule),
            lambda t: q.uniform_many_hs(t, [1, 7, 40], rule=rule),
        ),
        (
            "adaptive",
            lambda r: q.adaptive(r, 1e-2, rule=rule, accept=accept),
            lambda t: q.adaptive_many_tols(t, [0.0, 1e-2, 1.0], rule=rule, accept=accept),
        ),
        (
            "global",
            lambda r: q.global_adaptive(r, tol=1e-3, max_points=30, rule=rule),
            lambda t: q.global_adaptive_many(t, max_points=25, rule=rule),
        ),
        ("causal", lambda r: q.causal(r, 1e-2, rule=rule), lambda t: q.causal_many(t, 1e-3, rule=rule)),
        (
            "fixed",
            lambda r: q.fixed(r, [3, 4, 50, 51, 200], rule=rule),
            lambda t: q.fixed_many(t, [3, 4, 50, 51, 200], rule=rule),
        ),
    ]


@pytest.fixture(
    params=[("trapezoid", "fine"), ("trapezoid", "coarse"), ("simpson", "fine"), ("simpson", "richardson")]
)
def python_copy(request):
    """A built-in rule registered again without its compiled kernels: the generic samplers run it."""
    name, accept = request.param
    rule = q.register_rule(
        dataclasses.replace(q.get_rule(name), name=f"{name}_python", code=None, uniform=None, adaptive=None)
    )
    yield name, rule.name, accept
    del q.RULES[rule.name]


def test_the_generic_samplers_equal_the_compiled_kernels_bitwise(python_copy):
    compiled, generic, accept = python_copy
    trajs = _signals()
    for (name, single_c, many_c), (_, single_g, many_g) in zip(
        _calls(compiled, accept), _calls(generic, accept)
    ):
        for r in trajs:
            a, b = single_c(r), single_g(r)
            assert a.value == b.value and np.array_equal(a.pivots, b.pivots), name
        (va, na), (vb, nb) = many_c(trajs), many_g(trajs)
        assert np.array_equal(va, vb) and np.array_equal(na, nb), name


def _left(r, a, b, dt, gamma):
    return (b - a) * dt * q.kernels.wr(r, a, dt, gamma)


def _left_composite(r, piv, n, dt, gamma):
    return float(sum(_left(r, piv[k], piv[k + 1], dt, gamma) for k in range(n - 1)))


def _left_split(r, i, j, t, dt, gamma):
    c = (i + j) // 2
    return (
        abs(_left(r, i, j, dt, gamma) - _left(r, i, c, dt, gamma) - _left(r, c, j, dt, gamma)) > t or t == 0.0
    )


def _left_accepted(r, i, j, dt, gamma, mode):
    c = (i + j) // 2
    return _left(r, i, c, dt, gamma) + _left(r, c, j, dt, gamma)


def _left_node(r, i, j, dt, gamma, record, piv, n):
    if j - i <= 1:
        return _left(r, i, j, dt, gamma), 0.0, True
    c = (i + j) // 2
    if record:
        piv[n] = c
    fine = _left(r, i, c, dt, gamma) + _left(r, c, j, dt, gamma)
    return fine, abs(_left(r, i, j, dt, gamma) - fine), j - i == 2


LEFT = q.Rule(
    name="left_test",
    composite=_left_composite,
    split=_left_split,
    points=lambda i, j: [(i + j) // 2] if j - i > 1 else None,
    accepted=_left_accepted,
    node=_left_node,
    node_points=lambda i, j: [(i + j) // 2] if j - i > 1 else [],
    root_points=lambda L: [],
    coarse=_left,
    order=1,
    error_constant=2.0,
    accept_modes=("fine",),
    description="left Riemann sums (a test rule)",
)


@pytest.fixture
def left():
    q.register_rule(LEFT)
    yield LEFT.name
    del q.RULES[LEFT.name]


def test_a_rule_registered_in_python_works_in_every_sampler(left):
    trajs = _signals()
    for name, single, many in _calls(left, "fine"):
        for r in trajs:
            res = single(r)
            L = len(r)
            assert res.pivots[0] == 0 and res.pivots[-1] == L - 1 and np.all(np.diff(res.pivots) > 0), name
            assert res.n_points == len(res.pivots)
            # Left sums are exact on constants: every sampler gives c * (L - 1).
            assert single(np.full(L, 2.5)).value == pytest.approx(2.5 * (L - 1), rel=1e-12), name
        values, counts = many(trajs)
        src = q.CallbackSource(
            [len(r) for r in trajs], lambda t, i: np.array([float(trajs[s][k]) for s, k in zip(t, i)])
        )
        lv, lc = many(src)
        assert np.array_equal(values, lv) and np.array_equal(counts, lc), name
        assert src.n_evaluations <= int(np.sum(counts))
    # Left sums are first order: uniform h = 1 is within dt * |f(T) - f(0)| / 2 of G.
    r = np.sin(np.arange(600) / 30.0)
    assert abs(q.uniform(r, 1, rule=left).value - q.full(r)) <= 0.5 * abs(r[-1] - r[0]) + 1e-12


def test_registration_checks(left):
    with pytest.raises(InvalidArgument, match="already registered"):
        q.register_rule(LEFT)
    with pytest.raises(
        InvalidArgument, match=r"unknown accept mode 'coarse' for rule 'left_test' \(valid: 'fine'\)"
    ):
        q.adaptive(np.arange(9.0), 1.0, rule=left, accept="coarse")
    with pytest.raises(InvalidArgument, match="unknown rule 'nope'"):
        q.uniform(np.arange(9.0), 2, rule="nope")
    with pytest.raises(InvalidArgument, match="must be a Rule"):
        q.register_rule("left")
