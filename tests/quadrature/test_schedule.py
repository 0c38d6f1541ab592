"""Fixed schedules, and properties and argument checks shared by every sampler."""

from __future__ import annotations

import numpy as np
import pytest

from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.testing.reference import composite_simpson

EPS = np.finfo(np.float64).eps


# -- fixed schedules ----------------------------------------------------------------------------

def test_fixed_clips_to_each_trajectory_and_matches_numpy():
    rng = np.random.default_rng(11)
    sched = np.array([0, 3, 10, 50, 200, 999, 1000, 5000])
    trajs = [rng.normal(size=L) for L in (1, 2, 4, 11, 51, 1000, 1001, 6000)]
    for r in trajs:
        L = len(r)
        res = q.fixed(r, sched, dt=0.5, gamma=0.99)
        expected = sorted({0, L - 1} | {int(p) for p in sched if p < L - 1})
        assert res.pivots.tolist() == expected
        p = res.pivots
        np.testing.assert_allclose(res.value, np.trapezoid(0.99 ** (p * 0.5) * r[p], x=p * 0.5), rtol=1e-12,
                                   atol=1e-12)
        s = q.fixed(r, sched, rule="simpson")
        assert s.value == composite_simpson(r, expected, 1.0, 1.0)
    for parallel in (False, True):
        for rule in ("trapezoid", "simpson"):
            v, n = q.fixed_many(trajs, sched, dt=0.5, gamma=0.99, rule=rule, parallel=parallel)
            singles = [q.fixed(r, sched, dt=0.5, gamma=0.99, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]
    r = rng.normal(size=300)
    assert q.fixed(r, np.arange(300)).value == q.full(r)
    assert q.fixed(r, []).pivots.tolist() == [0, 299]
    assert q.fixed(r, q.uniform(r, 7).pivots).value == q.uniform(r, 7).value


@pytest.mark.parametrize("parallel", [False, True])
def test_global_and_causal_many_equal_single(parallel):
    rng = np.random.default_rng(12)
    trajs = [np.cumsum(rng.normal(size=L)).astype(np.float32) for L in (1, 2, 3, 5, 17, 1000, 4097)]
    for source in (trajs, TrajectorySet.from_list(trajs, dtype=np.float32)):
        for rule in ("trapezoid", "simpson"):
            v, n = q.global_adaptive_many(source, tol=1e-2, max_points=60, dt=0.1, rule=rule,
                                          parallel=parallel)
            singles = [q.global_adaptive(r, tol=1e-2, max_points=60, dt=0.1, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]
            v, n = q.causal_many(source, 0.1, dt=0.1, gamma=0.95, rule=rule, parallel=parallel)
            singles = [q.causal(r, 0.1, dt=0.1, gamma=0.95, rule=rule) for r in trajs]
            assert v.tolist() == [s.value for s in singles] and n.tolist() == [s.n_points for s in singles]


# -- bad inputs ---------------------------------------------------------------------------------

GOOD = np.arange(5.0)
BAD_CALLS = [
    (lambda: q.global_adaptive(GOOD), r"needs tol or max_points"),
    (lambda: q.global_adaptive_many([GOOD]), r"needs tol or max_points"),
    (lambda: q.global_adaptive(GOOD, max_points=1),
     r"max_points must be an integer >= 2 for rule 'trapezoid', got 1"),
    (lambda: q.global_adaptive(GOOD, max_points=2, rule="simpson"),
     r"max_points must be an integer >= 3 for rule 'simpson', got 2"),
    (lambda: q.global_adaptive(GOOD, max_points=4.5),
     r"max_points must be an integer >= 2 for rule 'trapezoid', got 4.5"),
    (lambda: q.global_adaptive(GOOD, max_points="4"), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, max_points=float("nan")), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, max_points=True), r"max_points must be an integer"),
    (lambda: q.global_adaptive(GOOD, tol=-1.0), r"tol must be a number >= 0"),
    (lambda: q.global_adaptive(GOOD, tol=float("nan")), r"tol must be a number >= 0"),
    (lambda: q.global_adaptive(GOOD, tol=1.0, rule="xyz"), r"unknown rule 'xyz'"),
    (lambda: q.global_adaptive(np.array([1.0, np.nan]), tol=1.0), r"rewards must be finite"),
    (lambda: q.global_adaptive(GOOD, tol=1.0, dt=0.0), r"dt must be a positive finite number"),
    (lambda: q.causal(GOOD, -1.0), r"tol must be a number >= 0"),
    (lambda: q.causal(GOOD, None), r"tol must be a number >= 0"),
    (lambda: q.causal(GOOD, 1.0, gamma=2.0), r"gamma must be in \(0, 1\]"),
    (lambda: q.causal_many([GOOD, np.zeros(0)], 1.0), r"trajectories\[1\] is empty"),
    (lambda: q.causal(np.zeros((2, 2)), 1.0), r"rewards must be 1-D"),
    (lambda: q.causal(GOOD, 1.0, min_step=0), r"min_step must be an integer >= 1, got 0"),
    (lambda: q.causal_many([GOOD], 1.0, min_step=2.5), r"min_step must be an integer >= 1, got 2.5"),
    (lambda: q.fixed(GOOD, [3, 1]), r"pivots must be strictly increasing, got 3 then 1 at index 1"),
    (lambda: q.fixed(GOOD, [1, 1]), r"pivots must be strictly increasing"),
    (lambda: q.fixed(GOOD, [-1, 2]), r"pivots must be >= 0, got -1"),
    (lambda: q.fixed(GOOD, [0.5, 2.0]), r"pivots must be integers"),
    (lambda: q.fixed(GOOD, [[1, 2]]), r"pivots must be a 1-D array"),
    (lambda: q.fixed_many([GOOD], [2, 1]), r"pivots must be strictly increasing"),
    (lambda: q.fixed(GOOD, [1], rule="nope"), r"unknown rule 'nope'"),
    (lambda: q.uniform(GOOD, 0, rule="simpson"), r"h must be an integer >= 1, got 0"),
    (lambda: q.adaptive(GOOD, 1.0, rule="simpson", accept="xyz"),
     r"unknown accept mode 'xyz' for rule 'simpson' \(valid: 'fine', 'coarse', 'richardson'\)"),
]


@pytest.mark.parametrize("call,match", BAD_CALLS, ids=[m for _, m in BAD_CALLS])
def test_bad_input_raises_invalid_argument(call, match):
    with pytest.raises(InvalidArgument, match=match):
        call()
