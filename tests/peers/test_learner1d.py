"""The Learner1D peer: python-adaptive's learner on the reward grid, on mcquad's budget terms."""

import numpy as np
import pytest

pytest.importorskip("adaptive")

from mcquad import quadrature as quad  # noqa: E402
from mcquad.errors import InvalidArgument  # noqa: E402
from mcquad.experiments.methods import get_method  # noqa: E402
from mcquad.experiments.spec import load_spec  # noqa: E402
from mcquad.peers.learner1d import _Run, learner1d_many  # noqa: E402
from mcquad.quadrature.sources import CallbackSource  # noqa: E402


def pivots(r, m):
    run = _Run(len(r), m)
    while (i := run.ask()) is not None:
        run.tell(i, float(r[i]))
    return np.asarray(run.seen)


def test_pivots_are_distinct_grid_indices_within_the_budget():
    rng = np.random.default_rng(0)
    for L in (1, 2, 3, 10, 257, 1000):
        r = np.cumsum(rng.normal(size=L))
        for m in (2, 3, 9, 50):
            p = pivots(r, m)
            assert len(p) == min(m, L)
            assert np.all(np.diff(p) > 0) and p[0] == 0 and p[-1] == L - 1
            v, n = learner1d_many([r], m)
            assert n[0] == len(p)
            assert v[0] == quad.fixed(r, p).value


def test_its_first_points_are_the_learners_own():
    # Learner1D asks for the bounds, then the middle: on an odd length they are grid points already.
    assert list(pivots(np.zeros(101), 3)) == [0, 50, 100]


def test_every_sample_at_the_resolution_floor_is_the_ground_truth():
    r = np.sin(np.linspace(0, 4, 40))
    v, n = learner1d_many([r], 1000)
    assert n[0] == 40 and v[0] == pytest.approx(quad.full(r), rel=1e-13)


def test_lazy_source_evaluates_each_observed_reward_once_in_batches():
    rng = np.random.default_rng(1)
    trajs = [rng.normal(size=L).cumsum() for L in (50, 120, 7)]
    want = learner1d_many(trajs, 17, dt=0.1, gamma=0.9)
    calls = []

    def fn(traj, idx):
        calls.append(len(idx))
        return np.array([trajs[t][i] for t, i in zip(traj, idx)])

    src = CallbackSource([len(t) for t in trajs], fn)
    got = learner1d_many(src, 17, dt=0.1, gamma=0.9)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert src.n_evaluations == want[1].sum() and max(calls) == 3  # one request per round, all trajectories


def test_beats_uniform_on_a_sharp_step():
    # The curvature loss puts its points at the step: at equal points its error is far smaller.
    L = 4001
    r = np.tanh((np.linspace(0, 1, L) - 0.3) / 0.002)
    G = quad.full(r)
    v, n = learner1d_many([r], 65)
    u, nu = quad.uniform_many([r], (L - 1) // 63)
    assert n[0] <= nu[0] and abs(v[0] - G) < 0.01 * abs(u[0] - G)


def test_bad_max_points():
    with pytest.raises(InvalidArgument, match="max_points"):
        learner1d_many([np.ones(5)], 1)


def test_a_sweep_method_in_reproduce_compare():
    assert get_method("learner1d").parameter == "max_points" and get_method("learner1d").peer
    for quick in (False, True):
        assert "learner1d" in [m.label for m in load_spec("compare", quick=quick).methods]
