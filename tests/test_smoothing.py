"""Polynomial reward smoothing in warped time."""

import json

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from mcquad.errors import InvalidArgument
from mcquad.smoothing import SMOOTHING_DEGREE, smooth_polynomial, smooth_set, warped_time
from mcquad.trajectories import TrajectorySet


def concat(trajs):
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in trajs])]).astype(np.int64)
    return np.concatenate(trajs), offsets


def test_warped_time():
    x = warped_time(50_001)
    assert x[0] == 0.0
    np.testing.assert_allclose(x[[10_000, 50_000]], [1 - 1 / 1.3, 1 - 1.3**-5], rtol=1e-14)
    np.testing.assert_allclose(warped_time(5, scale=2.0, base=4.0), 1 - 4.0 ** (-np.arange(5) / 2), rtol=1e-14)


@pytest.mark.parametrize("length, degree", [(50_000, 7), (50_000, 5), (3000, 7), (40, 3)])
def test_recovers_a_polynomial_in_warped_time_exactly(length, degree):
    rng = np.random.default_rng(length + degree)
    x = warped_time(length)
    r = Polynomial(rng.normal(size=degree + 1) * 10)(x)
    fitted = smooth_polynomial(r, np.array([0, length]), degree)
    # exact up to rounding: a few ulps of the largest value
    np.testing.assert_allclose(fitted, r, rtol=0, atol=1e-12 * np.abs(r).max())


@pytest.mark.parametrize("degree", [0, 1, 3, 5])
def test_matches_numpy_polynomial_fit(degree):
    rng = np.random.default_rng(degree)
    trajs = [rng.normal(size=n) + np.sin(np.arange(n) / 50) for n in (200, 200, 517, 1000)]
    rewards, offsets = concat(trajs)
    fitted = smooth_polynomial(rewards, offsets, degree)
    for s, r in enumerate(trajs):
        x = warped_time(len(r))
        # Polynomial.fit maps x to [-1, 1] and solves by lstsq: well conditioned up to degree 5
        ref = Polynomial.fit(x, r, degree)(x)
        np.testing.assert_allclose(fitted[offsets[s]:offsets[s + 1]], ref, rtol=1e-10, atol=1e-12)


def _longdouble_fit(r, degree):
    """Reference fit in extended precision: Legendre basis, modified Gram-Schmidt done twice."""
    n = len(r)
    t = np.arange(n, dtype=np.longdouble)
    x = 1 - np.exp(-t * np.log(np.longdouble("1.3")) / np.longdouble(10000))
    u = 2 * x / x[-1] - 1
    cols = [np.ones(n, np.longdouble), u.copy()]
    for k in range(1, degree):
        cols.append(((2 * k + 1) * u * cols[k] - k * cols[k - 1]) / (k + 1))
    q = []
    for v in cols[: degree + 1]:
        for _ in range(2):
            for e in q:
                v = v - (e @ v) * e
        q.append(v / np.sqrt(v @ v))
    y = np.asarray(r, np.longdouble)
    fit = np.zeros(n, np.longdouble)
    for e in q:
        fit += (e @ y) * e
    return fit


def test_stable_at_degree_7_over_50000_points():
    rng = np.random.default_rng(7)
    n = 50_000
    t = np.arange(n)
    r = 3.0 + np.sin(t / 3000) + 0.5 * rng.normal(size=n) + (t > 20_000) * 2.0
    fitted = smooth_polynomial(r, np.array([0, n]), 7)
    ref = _longdouble_fit(r, 7)
    err = np.abs(fitted - ref).max()
    assert np.isfinite(np.longdouble(err)) and err <= 1e-12 * np.abs(r).max()
    # residual orthogonal to every monomial x^k, k <= 7 (normal equations of the fit)
    x = warped_time(n)
    res = r - fitted
    for k in range(8):
        xk = x**k
        assert abs(xk @ res) <= 1e-10 * np.linalg.norm(xk) * np.linalg.norm(res)
    # and a degree-7 fit is better than degree 5 (it contains it)
    assert np.sum(res**2) <= np.sum((r - smooth_polynomial(r, np.array([0, n]), 5)) ** 2)


def test_groups_of_equal_lengths_equal_one_at_a_time():
    rng = np.random.default_rng(3)
    lengths = [1, 2, 5, 8, 300, 300, 1200, 300, 8, 1, 4000]
    trajs = [rng.normal(size=n).cumsum() for n in lengths]
    rewards, offsets = concat(trajs)
    fitted = smooth_polynomial(rewards, offsets, 7)
    for s, r in enumerate(trajs):
        alone = smooth_polynomial(r, np.array([0, len(r)]), 7)
        np.testing.assert_allclose(fitted[offsets[s]:offsets[s + 1]], alone, rtol=1e-13, atol=1e-13)
        if len(r) <= 8:  # at most degree + 1 points: interpolated exactly
            np.testing.assert_allclose(alone, r, rtol=1e-9, atol=1e-9)


def test_float32_in_float32_out():
    r = np.linspace(0, 1, 1000, dtype=np.float32) ** 2
    out = smooth_polynomial(r, np.array([0, 1000]), 3)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, r, atol=1e-5)


def test_smooth_set_records_the_smoothing(tmp_path):
    rng = np.random.default_rng(0)
    ts = TrajectorySet.from_list([rng.normal(size=n) for n in (100, 250, 100)], seeds=[4, 5, 6],
                                 meta={"env_id": "mcquad/Hopper-v0"}, dtype=np.float32)
    sm = smooth_set(ts, SMOOTHING_DEGREE["Hopper"])
    assert sm.meta["smoothing"] == {"kind": "polynomial", "degree": 7, "warp": "1 - 1.3**(-t/10000)"}
    assert sm.meta["env_id"] == "mcquad/Hopper-v0"
    np.testing.assert_array_equal(sm.offsets, ts.offsets)
    np.testing.assert_array_equal(sm.seeds, ts.seeds)
    assert sm.rewards.dtype == np.float32
    np.testing.assert_array_equal(sm.rewards, smooth_polynomial(ts.rewards, ts.offsets, 7))
    sm.save(tmp_path / "sm")
    meta = json.loads((tmp_path / "sm" / "meta.json").read_text())
    assert meta["smoothing"]["degree"] == 7
    assert TrajectorySet.load(tmp_path / "sm").meta["smoothing"] == sm.meta["smoothing"]


def test_degree_table():
    assert SMOOTHING_DEGREE == {"InvertedDoublePendulum": None, "Swimmer": 7, "Hopper": 7, "Ant": 5,
                                "HalfCheetah": 5}


@pytest.mark.parametrize("kwargs, match", [
    ({"degree": -1}, "degree"),
    ({"degree": 2.0}, "degree"),
    ({"degree": True}, "degree"),
    ({"degree": 3, "scale": 0.0}, "scale"),
    ({"degree": 3, "base": 1.0}, "base"),
    ({"degree": 3, "offsets": np.array([0, 5])}, "offsets"),
    ({"degree": 3, "offsets": np.array([0, 4, 4, 10])}, "offsets"),
    ({"degree": 3, "rewards": np.arange(10)}, "rewards"),
])
def test_bad_arguments(kwargs, match):
    args = {"rewards": np.zeros(10), "offsets": np.array([0, 4, 10])}
    args.update(kwargs)
    with pytest.raises(InvalidArgument, match=match):
        smooth_polynomial(args.pop("rewards"), args.pop("offsets"), args.pop("degree"), **args)
    if match in ("degree", "scale", "base"):
        ts = TrajectorySet.from_list([np.zeros(10)])
        with pytest.raises(InvalidArgument, match=match):
            smooth_set(ts, kwargs["degree"], **{k: v for k, v in kwargs.items() if k in ("scale", "base")})
