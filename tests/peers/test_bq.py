"""Bayesian quadrature per trajectory (emukit over GPy): against analytic integrals and the trapezoid."""

import numpy as np
import pytest

pytest.importorskip("emukit")
pytest.importorskip("GPy")

from mcquad import quadrature as quad  # noqa: E402
from mcquad.errors import InvalidArgument  # noqa: E402
from mcquad.peers.bq import _max_likelihood, bq_many, design  # noqa: E402


def test_design_is_even_with_both_ends_and_never_more_than_the_trajectory():
    assert design(101, 5).tolist() == [0, 25, 50, 75, 100]
    assert design(4, 9).tolist() == [0, 1, 2, 3]
    assert design(10, 1).tolist() == [0, 9]


def test_smooth_integrals_within_their_posterior_error_and_better_than_the_trapezoid():
    t = np.linspace(0, 3, 301)
    ks = np.linspace(1, 2, 6)
    exact = (1 - np.cos(3 * ks)) / ks  # integral of sin(k t) over [0, 3]
    res = bq_many([np.sin(k * t) for k in ks], 9, dt=0.01)
    assert res.n_points.tolist() == [9] * 6
    err = np.abs(res.values - exact)
    assert np.all(err <= 3 * res.std), (err, res.std)
    trap, _ = quad.uniform_many([np.sin(k * t) for k in ks], 300 // 8, dt=0.01)  # the same 9 points
    assert np.all(err < np.abs(trap - exact))


def test_discount_weights_the_curve_and_constants_are_exact():
    r = np.full(201, 2.0)
    res = bq_many([r], 7, dt=0.01, gamma=1.0)
    assert res.values[0] == pytest.approx(4.0, abs=1e-12) and res.std[0] == 0.0
    g = 0.5
    t = np.arange(201) * 0.01
    res = bq_many([r], 9, dt=0.01, gamma=g)
    exact = 2.0 * (1 - g ** 2) / np.log(1 / g)  # integral of 2 g^t over [0, 2]
    assert abs(res.values[0] - exact) <= 3 * res.std[0] + 1e-9 and res.std[0] > 0
    assert abs(res.values[0] - exact) < abs(np.trapezoid(2.0 * g ** t[::25], t[::25]) - exact)


def test_the_likelihood_prefers_a_long_lengthscale_for_a_slow_curve():
    t = np.linspace(0, 10, 11)
    slow, _ = _max_likelihood(t, np.sin(t / 5) - np.sin(t / 5).mean(), 0.01, 10.0)
    fast, _ = _max_likelihood(t, np.sin(3 * t) - np.sin(3 * t).mean(), 0.01, 10.0)
    assert slow > 2 * fast


@pytest.mark.parametrize("bad", [1, 2.5, True, -3])
def test_bad_point_counts_are_one_line_errors(bad):
    with pytest.raises(InvalidArgument, match="n_points"):
        bq_many([np.ones(5)], bad)
