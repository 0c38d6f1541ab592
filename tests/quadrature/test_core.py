"""Tests of mcquad.quadrature against the pure-Python reference, closed forms and the paper."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.testing import reference as ref
from mcquad.testing.reference import check_pivots, signals

EPS = np.finfo(np.float64).eps
LENGTHS = (1, 2, 3, 4, 5, 17, 1000)
TOLS = (0.0, 1e-9, 1e-4, 1e-2, 0.3, 1.0, 10.0, 1e3, math.inf)


# -- against the reference ----------------------------------------------------------------------

@pytest.mark.parametrize("L", LENGTHS)
def test_adaptive_matches_reference_exactly(L):
    rng = np.random.default_rng(L)
    for name, r in signals(rng, L).items():
        for dt, gamma in [(1.0, 1.0), (0.01, 1.0), (3.0, 0.999), (1.0, 0.9)]:
            for tol in TOLS:
                for accept in ("fine", "coarse"):
                    res = q.adaptive(r, tol, dt=dt, gamma=gamma, accept=accept)
                    value, pivots = ref.adaptive(r, tol, dt, gamma, accept)
                    ctx = (name, dt, gamma, tol, accept)
                    assert res.value == value, ctx  # bitwise: same expressions, same sum tree
                    assert res.pivots.tolist() == pivots, ctx
                    assert res.n_points == len(pivots), ctx


def test_a_small_case_by_hand_and_the_strict_test():
    r = np.array([0.0, 0.0, 0.0, 0.0, 4.0])
    # Q(0,4) = 4*(0+4)/2 = 8, Q(0,2) = 0, Q(2,4) = 2*(0+4)/2 = 4: |8 - 0 - 4| = 4, not > 4: accept.
    fine, coarse = q.adaptive(r, 4.0), q.adaptive(r, 4.0, accept="coarse")
    assert (fine.value, coarse.value) == (4.0, 8.0)
    assert fine.pivots.tolist() == coarse.pivots.tolist() == [0, 2, 4]
    # Just below: split; [0,2] accepts (0 vs 0), [2,4] has |4 - 0 - 2| = 2 > 3.9999/2: split again.
    res = q.adaptive(r, 3.9999)
    assert res.pivots.tolist() == [0, 1, 2, 3, 4] and res.value == q.full(r) == 2.0
    assert q.uniform(r, 3).pivots.tolist() == [0, 3, 4] and q.uniform(r, 3).value == 3 * 0 + 1 * (0 + 4) / 2


def test_tol0_matches_reference_exactly_for_every_small_length():
    # tol = 0 has its own kernel that unrolls blocks of up to 8 leaves: cover every block size.
    rng = np.random.default_rng(0)
    for L in list(range(1, 70)) + [1025, 4099]:
        r = rng.normal(size=L)
        for dt, gamma in [(1.0, 1.0), (0.3, 0.99)]:
            assert q.adaptive(r, 0.0, dt=dt, gamma=gamma).value == ref.adaptive(r, 0.0, dt, gamma)[0], L


@pytest.mark.parametrize("L", LENGTHS)
def test_uniform_and_full_match_reference_exactly(L):
    rng = np.random.default_rng(100 + L)
    for name, r in signals(rng, L).items():
        for dt, gamma in [(1.0, 1.0), (0.01, 1.0), (3.0, 0.999), (1.0, 0.9)]:
            assert q.full(r, dt=dt, gamma=gamma) == ref.full(r, dt, gamma)
            for h in (1, 2, 3, 4, 7, 16, 999, 1000, 5000):
                res = q.uniform(r, h, dt=dt, gamma=gamma)
                value, pivots = ref.uniform(r, h, dt, gamma)
                assert res.value == value, (name, dt, gamma, h)
                assert res.pivots.tolist() == pivots
                assert res.n_points == len(pivots)


def test_uniform_h1_is_full_and_tol0_visits_everything():
    r = np.random.default_rng(1).normal(size=777)
    assert q.uniform(r, 1).value == q.full(r)
    res = q.adaptive(np.ones(777), 0.0)  # constant: the strict test alone would accept at once
    assert res.n_points == 777 and res.pivots.tolist() == list(range(777))
    assert q.adaptive(np.ones(777), 1e-300).n_points == 3


def test_uniform_against_scipy_trapezoid_on_pivots():
    rng = np.random.default_rng(7)
    for L in (2, 3, 17, 1000, 1001):
        r = rng.normal(size=L)
        for dt, gamma in [(1.0, 1.0), (0.05, 0.97)]:
            for h in (1, 3, 10, 64):
                res = q.uniform(r, h, dt=dt, gamma=gamma)
                p = res.pivots
                expected = scipy.integrate.trapezoid(gamma ** (p * dt) * r[p], x=p * dt)
                # Different summation order (running vs pairwise): agree to a few ulps of the sum of |terms|.
                scale = dt * np.abs(r).sum() * h + 1e-300
                assert abs(res.value - expected) <= 50 * EPS * scale


# -- batch forms ----------------------------------------------------------------------------

def _ragged(rng, dtype=np.float64):
    lengths = [1, 2, 3, 5, 17, 1000, 4097, 300]
    return [np.cumsum(rng.normal(size=L)).astype(dtype) for L in lengths]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("parallel", [False, True])
def test_many_equal_single(dtype, parallel):
    rng = np.random.default_rng(3)
    trajs = _ragged(rng, dtype)
    ts = TrajectorySet.from_list(trajs, dtype=dtype)
    for source in (trajs, ts):
        for dt, gamma in [(1.0, 1.0), (0.1, 0.95)]:
            full = q.full_many(source, dt=dt, gamma=gamma, parallel=parallel)
            assert full.tolist() == [q.full(r, dt=dt, gamma=gamma) for r in trajs]
            for h in (1, 4, 33):
                v, n = q.uniform_many(source, h, dt=dt, gamma=gamma, parallel=parallel)
                singles = [q.uniform(r, h, dt=dt, gamma=gamma) for r in trajs]
                assert v.tolist() == [s.value for s in singles]
                assert n.tolist() == [s.n_points for s in singles]
                assert v.dtype == np.float64 and n.dtype == np.int64
            tols = [0.0, 1e-3, 0.5, 20.0]
            for accept in ("fine", "coarse"):
                V, N = q.adaptive_many_tols(source, tols, dt=dt, gamma=gamma, accept=accept,
                                            parallel=parallel)
                assert V.shape == N.shape == (len(tols), len(trajs))
                for k, tol in enumerate(tols):
                    v, n = q.adaptive_many(source, tol, dt=dt, gamma=gamma, accept=accept, parallel=parallel)
                    singles = [q.adaptive(r, tol, dt=dt, gamma=gamma, accept=accept) for r in trajs]
                    assert v.tolist() == V[k].tolist() == [s.value for s in singles]
                    assert n.tolist() == N[k].tolist() == [s.n_points for s in singles]
            V, N = q.uniform_many_hs(source, [1, 4, 33], dt=dt, gamma=gamma, parallel=parallel)
            assert V[1].tolist() == q.uniform_many(source, 4, dt=dt, gamma=gamma)[0].tolist()
            assert N[2].tolist() == q.uniform_many(source, 33, dt=dt, gamma=gamma)[1].tolist()


def test_many_on_a_memory_mapped_set_and_a_2d_array(tmp_path):
    rng = np.random.default_rng(4)
    X = rng.normal(size=(6, 257)).astype(np.float32)
    TrajectorySet.from_list(list(X), dtype=np.float32).save(tmp_path / "set")
    ts = TrajectorySet.load(tmp_path / "set")
    assert not np.asarray(ts.rewards).flags.writeable
    for source in (ts, X):
        v, n = q.adaptive_many(source, 0.1)
        assert v.tolist() == [q.adaptive(x, 0.1).value for x in X]
        assert n.tolist() == [q.adaptive(x, 0.1).n_points for x in X]
        assert q.full_many(source).tolist() == [q.full(x) for x in X]
    empty_v, empty_n = q.adaptive_many([], 1.0)
    assert empty_v.shape == empty_n.shape == (0,)


# -- closed forms and convergence ------------------------------------------------------------

CLOSED_FORMS = {
    # name: (f, exact integral over [0, T], T)
    "poly": (lambda t: 3 * t**2 - 2 * t + 1, lambda T: T**3 - T**2 + T, 2.0),
    "exp": (np.exp, lambda T: math.exp(T) - 1, 3.0),
    "sin": (np.sin, lambda T: 1 - math.cos(T), 4.0),
}


@pytest.mark.parametrize("name", sorted(CLOSED_FORMS))
def test_uniform_converges_at_order_two(name):
    f, exact, T = CLOSED_FORMS[name]
    L = 2**12 + 1
    dt = T / (L - 1)
    r = f(np.arange(L) * dt)
    hs = np.array([8, 16, 32, 64, 128])
    errors = np.array([abs(q.uniform(r, int(h), dt=dt).value - exact(T)) for h in hs])
    order = np.polyfit(np.log(hs * dt), np.log(errors), 1)[0]
    assert 1.95 < order < 2.05, order  # trapezoid: error = -(T/12) f''(xi) h^2 + O(h^4)


def test_discounted_constant_converges_at_order_two():
    gamma, T, L = 0.5, 4.0, 2**12 + 1
    dt = T / (L - 1)
    exact = (1 - gamma**T) / -math.log(gamma)  # integral of gamma**t over [0, T]
    assert abs(q.full(np.ones(L), dt=dt, gamma=gamma) - exact) < 1e-6
    hs = np.array([8, 16, 32, 64, 128])
    errors = [abs(q.uniform(np.ones(L), int(h), dt=dt, gamma=gamma).value - exact) for h in hs]
    assert 1.95 < np.polyfit(np.log(hs * dt), np.log(errors), 1)[0] < 2.05


@pytest.mark.parametrize("name", sorted(CLOSED_FORMS))
def test_adaptive_error_shrinks_with_tol_and_follows_n_squared(name):
    f, exact, T = CLOSED_FORMS[name]
    L = 2**16 + 1
    dt = T / (L - 1)
    r = f(np.arange(L) * dt)
    G = q.full(r, dt=dt)
    tols = 10.0 ** -np.arange(2, 8)
    res = [q.adaptive(r, tol, dt=dt) for tol in tols]
    n = np.array([x.n_points for x in res])
    err = np.array([abs(x.value - G) for x in res])
    assert np.all(np.diff(n) > 0)
    # Accepting the finer estimate leaves ~|diff|/3 per accepted interval, well inside tol here.
    assert np.all(err <= tols), (err, tols)
    # Smooth integrand: the error against the continuous integral falls like n^-2.
    cont = np.array([abs(x.value - exact(T)) for x in res])
    order = np.polyfit(np.log(n), np.log(cont), 1)[0]
    assert -2.3 < order < -1.7, order


# -- Proposition 4.1 -----------------------------------------------------------------------------

@pytest.mark.parametrize("a,b,C", [(0.0, 1.0, 1.0), (-1.0, 2.0, 3.5), (2.0, 2.5, 40.0)])
def test_prop41_error_of_the_extremal_quadratic(a, b, C):
    for N in (2, 3, 5, 17, 65):
        h = 8  # fine samples per uniform step
        L = (N - 1) * h + 1
        dt = (b - a) / (L - 1)
        x = a + np.arange(L) * dt
        res = q.uniform(C * x**2 / 2, h, dt=dt)
        assert res.n_points == N
        exact = C * (b**3 - a**3) / 6
        predicted = (b - a) ** 3 * C / (12 * (N - 1) ** 2)  # Eq. (13)-(14); the paper prints (b-a)^2
        assert res.value - exact == pytest.approx(predicted, rel=1e-9, abs=1e-12)


def test_prop41_bound_holds_on_random_functions_with_bounded_curvature():
    rng = np.random.default_rng(41)
    a, b, C = 0.0, 3.0, 2.0
    for _ in range(20):
        k = rng.integers(1, 6)
        amp, om, ph = rng.normal(size=k), rng.uniform(0.1, 4.0, size=k), rng.uniform(0, 2 * np.pi, size=k)
        amp *= C / np.sum(np.abs(amp) * om**2)  # |f''| <= sum |a_k| w_k^2 = C
        f = lambda x: np.sin(np.multiply.outer(x, om) + ph) @ amp  # noqa: E731
        exact = float(np.sum(amp / om * (np.cos(om * a + ph) - np.cos(om * b + ph))))
        for N in (2, 4, 9, 33):
            h = 4
            L = (N - 1) * h + 1
            dt = (b - a) / (L - 1)
            res = q.uniform(f(a + np.arange(L) * dt), h, dt=dt)
            assert abs(res.value - exact) <= (b - a) ** 3 * C / (12 * (N - 1) ** 2) * (1 + 1e-9) + 1e-12


def test_corollary42_adaptive_needs_the_uniform_number_of_points_on_the_quadratic():
    # On f0 = C x^2 / 2 any partition with n points has error >= the uniform one,
    # so reaching error <= eps costs at least 1 + (b-a)^(3/2) sqrt(C / (12 eps)) points.
    a, b, C, L = 0.0, 2.0, 1.0, 2**14 + 1
    dt = (b - a) / (L - 1)
    x = a + np.arange(L) * dt
    exact = C * (b**3 - a**3) / 6
    for tol in 10.0 ** -np.arange(1, 7):
        for accept in ("fine", "coarse"):
            res = q.adaptive(C * x**2 / 2, tol, dt=dt, accept=accept)
            err = abs(res.value - exact)
            assert res.n_points >= 1 + (b - a) ** 1.5 * math.sqrt(C / (12 * err)) * (1 - 1e-9)


# -- Hypothesis properties ---------------------------------------------------------------------

rewards_st = hnp.arrays(np.float64, st.integers(1, 300),
                        elements=st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False))
tol_st = st.one_of(st.just(0.0), st.floats(0, 1e4, allow_nan=False))
dt_st = st.sampled_from([1.0, 0.01, 2.5])
gamma_st = st.sampled_from([1.0, 0.999, 0.5])


@settings(max_examples=80, deadline=None)
@given(rewards_st, dt_st, gamma_st)
def test_prop_tol0_equals_full(r, dt, gamma):
    res = q.adaptive(r, 0.0, dt=dt, gamma=gamma)
    G = q.full(r, dt=dt, gamma=gamma)
    # Sum tree vs running sum: both within L*eps of the exact sum of |terms|.
    bound = 2 * len(r) * EPS * dt * np.abs(r).sum() + 1e-300
    assert abs(res.value - G) <= bound
    assert res.n_points == len(r)


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 400), st.integers(-50, 50), st.integers(-5, 5), tol_st, st.integers(1, 50),
       st.sampled_from(["fine", "coarse"]))
def test_prop_exact_on_linear_signals(L, alpha, beta, tol, h, accept):
    r = alpha + beta * np.arange(L, dtype=np.float64)
    exact = alpha * (L - 1) + beta * (L - 1) ** 2 / 2
    # Small integers and dt = 1: every Q is exact in binary, so equality is exact.
    assert q.full(r) == exact
    assert q.uniform(r, h).value == exact
    res = q.adaptive(r, tol, accept=accept)
    assert res.value == exact
    if tol > 0:
        assert res.n_points == min(L, 3)


@settings(max_examples=100, deadline=None)
@given(rewards_st, tol_st, st.integers(1, 400), dt_st, gamma_st, st.sampled_from(["fine", "coarse"]))
def test_prop_pivots_valid_and_many_equals_single(r, tol, h, dt, gamma, accept):
    L = len(r)
    a = q.adaptive(r, tol, dt=dt, gamma=gamma, accept=accept)
    u = q.uniform(r, h, dt=dt, gamma=gamma)
    check_pivots(a, L)
    check_pivots(u, L)
    trajs = [r, r[: max(1, L // 2)]]
    va, na = q.adaptive_many(trajs, tol, dt=dt, gamma=gamma, accept=accept)
    vu, nu = q.uniform_many(trajs, h, dt=dt, gamma=gamma)
    assert (va[0], na[0], vu[0], nu[0]) == (a.value, a.n_points, u.value, u.n_points)
    a1 = q.adaptive(trajs[1], tol, dt=dt, gamma=gamma, accept=accept)
    assert (va[1], na[1]) == (a1.value, a1.n_points)


# -- ĥ, results, registry ---------------------------------------------------------------------

def test_h_hat_by_hand():
    assert q.h_hat([11, 21], [3, 5]) == pytest.approx((10 / 2 + 20 / 4) / 2)
    assert q.h_hat([1, 11], [1, 11]) == 1.0  # L = 1 has no step and is left out
    assert math.isnan(q.h_hat([1, 1], [1, 1]))
    np.testing.assert_allclose(q.h_hat([11, 21], [[3, 5], [11, 21]]), [5.0, 1.0])
    ts = TrajectorySet.from_list([np.ones(50001)] * 3)
    _, n = q.adaptive_many(ts, 0.5)
    assert q.h_hat(ts, n) == 25000.0  # constant reward: 3 points, N_fg / (N - 1)
    with pytest.raises(InvalidArgument, match="n_points"):
        q.h_hat([11, 21], [3])
    with pytest.raises(InvalidArgument, match="n_points"):
        q.h_hat([11, 21], [1, 5])


def test_quadresult_is_frozen():
    res = q.adaptive(np.arange(10.0), 1.0)
    with pytest.raises(AttributeError):
        res.value = 0.0
    with pytest.raises(ValueError):
        res.pivots[0] = 3


# -- bad inputs ---------------------------------------------------------------------------------

GOOD = np.arange(5.0)
BAD_CALLS = [
    # One 1-D array is one trajectory, not L trajectories of one sample each; a scalar is no trajectory.
    (lambda: q.full_many(np.arange(5.0)), r"got one 1-D array of shape \(5,\)"),
    (lambda: q.adaptive_many(np.ones(9), 0.1), r"got one 1-D array"),
    (lambda: q.uniform_many([1.0, 2.0], 1), r"trajectories\[0\] must be 1-D, got shape \(\)"),
    (lambda: q.full(5.0), r"rewards must be 1-D \(L,\), got shape \(\)"),
    (lambda: q.uniform(np.float32(2.0), 1), r"rewards must be 1-D"),
    (lambda: TrajectorySet.from_list(np.arange(5.0)), r"got one 1-D array"),
    (lambda: TrajectorySet.from_list([3.0]), r"trajectories\[0\] must be 1-D"),
    # Finite rewards whose integral overflows float64: an error, not inf.
    (lambda: q.full(np.array([1e308, 1.7e308])), r"integral overflows float64"),
    (lambda: q.full_many([np.ones(3), np.array([1e308, 1.7e308])]), r"overflows float64 \(trajectory 1\)"),
    (lambda: q.adaptive_many_tols([np.array([1.7e308, 1.7e308, 1.7e308])], [0.0, 1.0]), r"overflows float64"),
    (lambda: q.global_adaptive_many([np.full(9, 1.7e308)], max_points=5), r"overflows float64"),
    (lambda: q.causal(np.full(9, 1.7e308), 0.1), r"overflows float64"),
    (lambda: q.fixed_many([np.full(9, 1.7e308)], [4]), r"overflows float64"),
    (lambda: q.full(np.array([1.0, np.nan])), r"rewards must be finite"),
    (lambda: q.full(np.array([1.0, np.inf])), r"rewards must be finite"),
    (lambda: q.adaptive(np.array([-np.inf]), 1.0), r"rewards must be finite"),
    (lambda: q.full(np.zeros(0)), r"rewards must hold at least one sample"),
    (lambda: q.full(np.zeros((2, 3))), r"rewards must be 1-D"),
    (lambda: q.full(np.array(["a", "b"])), r"rewards must be an array of real numbers"),
    (lambda: q.full(GOOD + 1j), r"rewards must be an array of real numbers"),
    (lambda: q.uniform(GOOD, 0), r"h must be an integer >= 1, got 0"),
    (lambda: q.uniform(GOOD, -3), r"h must be an integer >= 1, got -3"),
    (lambda: q.uniform(GOOD, 2.5), r"h must be an integer >= 1, got 2.5"),
    (lambda: q.uniform(GOOD, True), r"h must be an integer >= 1, got True"),
    (lambda: q.uniform(GOOD, float("nan")), r"h must be an integer >= 1, got nan"),
    (lambda: q.uniform(GOOD, "4"), r"h must be an integer >= 1, got '4'"),
    (lambda: q.uniform_many_hs([GOOD], [4, 0]), r"hs\[1\] must be an integer >= 1, got 0"),
    (lambda: q.adaptive(GOOD, -1.0), r"tol must be a number >= 0"),
    (lambda: q.adaptive(GOOD, float("nan")), r"tol must be a number >= 0 \(not NaN\), got nan"),
    (lambda: q.adaptive(GOOD, None), r"tol must be a number >= 0, got None"),
    (lambda: q.adaptive_many_tols([GOOD], [1.0, -2.0]), r"tols\[1\] must be a number >= 0"),
    (lambda: q.full(GOOD, dt=0.0), r"dt must be a positive finite number, got 0.0"),
    (lambda: q.full(GOOD, dt=-1.0), r"dt must be a positive finite number"),
    (lambda: q.full(GOOD, dt=math.inf), r"dt must be a positive finite number, got inf"),
    (lambda: q.full(GOOD, gamma=0.0), r"gamma must be in \(0, 1\], got 0.0"),
    (lambda: q.full(GOOD, gamma=1.5), r"gamma must be in \(0, 1\], got 1.5"),
    (lambda: q.full(GOOD, gamma=float("nan")), r"gamma must be in \(0, 1\], got nan"),
    (lambda: q.uniform(GOOD, 2, rule="xyz"), r"unknown rule 'xyz' \(valid: .*'trapezoid'"),
    (lambda: q.adaptive_many([GOOD], 1.0, rule="simpsonn"), r"unknown rule 'simpsonn'"),
    (lambda: q.adaptive(GOOD, 1.0, accept="xyz"), r"unknown accept mode 'xyz' for rule 'trapezoid' "
                                                  r"\(valid: 'fine', 'coarse'\)"),
    (lambda: q.adaptive_many([GOOD, np.array([1.0, np.nan])], 1.0),
     r"rewards must be finite .* trajectory 1 at index 1"),
    (lambda: q.uniform_many([GOOD, np.zeros(0)], 2), r"trajectories\[1\] is empty"),
    (lambda: q.full_many([GOOD, np.zeros((2, 2))]), r"trajectories\[1\] must be 1-D"),
    (lambda: q.full_many(3.0), r"trajectories must be a TrajectorySet, a reward source or a sequence"),
]


@pytest.mark.parametrize("call,match", BAD_CALLS, ids=[m for _, m in BAD_CALLS])
def test_bad_input_raises_invalid_argument(call, match):
    with pytest.raises(InvalidArgument, match=match):
        call()
    assert issubclass(InvalidArgument, ValueError)


def test_integral_float_h_is_accepted():
    assert q.uniform(GOOD, 2.0).pivots.tolist() == q.uniform(GOOD, 2).pivots.tolist() == [0, 2, 4]
    assert q.uniform(GOOD, np.int32(2)).n_points == 3


def test_finiteness_scan_is_remembered_only_for_read_only_loaded_sets(tmp_path):
    ts = TrajectorySet.from_list([np.ones(5)])
    q.full_many(ts)
    ts.rewards[2] = np.nan  # an in-memory set can change, so it is scanned on every call
    with pytest.raises(InvalidArgument, match="trajectory 0 at index 2"):
        q.full_many(ts)
    TrajectorySet.from_list([np.ones(5), np.ones(3)]).save(tmp_path / "s")
    np.save(tmp_path / "s" / "rewards.npy", np.array([1, 1, 1, 1, 1, 1, np.inf, 1]))
    bad = TrajectorySet.load(tmp_path / "s", verify=False)
    for _ in range(2):  # a failed scan is not remembered
        with pytest.raises(InvalidArgument, match="trajectory 1 at index 1"):
            q.adaptive_many(bad, 1.0)


def test_tol0_pivots_are_a_shared_read_only_range():
    a, b = q.adaptive(np.ones(10), 0.0), q.adaptive(np.ones(7), 0.0)
    assert a.pivots.tolist() == list(range(10)) and b.pivots.tolist() == list(range(7))
    assert not a.pivots.flags.writeable
