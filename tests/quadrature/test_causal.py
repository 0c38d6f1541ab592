"""The causal sampler against its slow reference; it never reads the future."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mcquad import quadrature as q
from mcquad.testing.reference import LENGTHS, SETTINGS, causal_ref, check_pivots, signals

EPS = np.finfo(np.float64).eps


# -- causal -------------------------------------------------------------------------------------

@pytest.mark.parametrize("L", LENGTHS)
def test_causal_matches_reference_exactly(L):
    rng = np.random.default_rng(70 + L)
    for name, r in signals(rng, L).items():
        for dt, gamma in SETTINGS:
            for rule in ("trapezoid", "simpson"):
                for tol, ms in [(0.0, 1), (1e-6, 1), (1e-2, 1), (1.0, 1), (1e3, 1), (math.inf, 1), (0.0, 3),
                                (1e-2, 7)]:
                    res = q.causal(r, tol, dt=dt, gamma=gamma, rule=rule, min_step=ms)
                    value, pivots = causal_ref(r, tol, dt, gamma, rule, ms)
                    ctx = (name, dt, gamma, rule, tol, ms)
                    assert res.value == value, ctx
                    assert res.pivots.tolist() == pivots, ctx
                    check_pivots(res, L)


@settings(max_examples=80, deadline=None)
@given(hnp.arrays(np.float64, st.integers(2, 400), elements=st.floats(-100, 100)),
       st.floats(0, 1), st.floats(1e-6, 1e3), st.integers(0, 2**32 - 1),
       st.sampled_from(["trapezoid", "simpson"]))
def test_prop_causal_reads_nothing_before_it_decides_to(r, u, tol, seed, rule):
    """Each observation is chosen from the observations read before it: changing the rewards after
    index t changes nothing until the first observation beyond t has been chosen."""
    L = len(r)
    t = int(u * (L - 1))
    changed = r.copy()
    changed[t + 1:] = np.random.default_rng(seed).normal(scale=50, size=L - t - 1)
    orders = []
    for x in (r, changed):
        order = []
        causal_ref(x, tol, 1.0, 1.0, rule, 1, order)
        orders.append(order)
        src = q.CallbackSource([L], lambda traj, idx, x=x: x[idx])
        asked = []
        q.causal_many(q.CallbackSource([L], lambda traj, idx, x=x: asked.extend(idx.tolist()) or x[idx]), tol,
                      rule=rule)
        assert asked == order  # the compiled machine asks in the reference's order, one point a call
        del src
    a, b = orders
    k = next(i for i, v in enumerate(a + [L]) if i == len(a) or v > t)  # the first read beyond t
    assert a[:k + 1] == b[:k + 1]


def test_causal_refines_the_terminal_jump_it_steps_over():
    r = np.array([-1.0] * 64 + [0.0])
    for rule in ("trapezoid", "simpson"):
        assert q.causal(r, 1e-9, rule=rule).value == -63.5 == q.full(r)
    assert q.causal(r, 5.0).value == -43.0  # a tolerance this large accepts the jump's step


def test_causal_zero_tol_is_the_ground_truth_and_smooth_signals_grow_the_step():
    rng = np.random.default_rng(9)
    r = rng.normal(size=777)
    res = q.causal(r, 0.0, dt=0.3, gamma=0.9)
    assert res.n_points == 777 and res.value == q.full(r, dt=0.3, gamma=0.9)
    L = 50001
    smooth = np.sin(np.arange(L) / L * 6.0) + 1.0
    noise = rng.normal(size=10_001)
    assert q.causal(noise, 1e-3).n_points > 9000  # noise looks like curvature everywhere
    for ms in (2, 10, 333):
        assert q.causal(noise, 1e-3, min_step=ms).n_points <= math.ceil(10_000 / ms) + 1
    G = q.full(smooth)  # ~5e4
    for rule in ("trapezoid", "simpson"):
        n_prev = 0
        for tol in (1.0, 0.1):
            c = q.causal(smooth, tol, rule=rule)
            assert n_prev < c.n_points < L / 20
            assert abs(c.value - G) <= 2 * tol, (rule, tol)  # errors per step add up to ~tol at most
            n_prev = c.n_points


@settings(max_examples=80, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 300), elements=st.floats(-1e3, 1e3)),
       st.one_of(st.just(0.0), st.floats(0, 1e4)), st.integers(1, 400), st.integers(3, 400),
       st.sampled_from([(1.0, 1.0), (0.01, 1.0), (2.5, 0.5)]))
def test_prop_every_method_observes_valid_pivots_and_many_equals_single(r, tol, h, mp, setting):
    dt, gamma = setting
    L = len(r)
    trajs = [r, r[: L // 2 + 1]]
    for rule in ("trapezoid", "simpson"):
        calls = [
            (lambda x: q.uniform(x, h, dt=dt, gamma=gamma, rule=rule),
             lambda: q.uniform_many(trajs, h, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.adaptive(x, tol, dt=dt, gamma=gamma, rule=rule),
             lambda: q.adaptive_many(trajs, tol, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.global_adaptive(x, tol=tol, max_points=mp, dt=dt, gamma=gamma, rule=rule),
             lambda: q.global_adaptive_many(trajs, tol=tol, max_points=mp, dt=dt, gamma=gamma, rule=rule)),
            (lambda x: q.causal(x, tol, dt=dt, gamma=gamma, rule=rule),
             lambda: q.causal_many(trajs, tol, dt=dt, gamma=gamma, rule=rule)),
        ]
        for single, many in calls:
            res = [single(x) for x in trajs]
            for x, one in zip(trajs, res):
                check_pivots(one, len(x))
            v, n = many()
            assert v.tolist() == [x.value for x in res] and n.tolist() == [x.n_points for x in res]
