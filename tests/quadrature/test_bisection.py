"""bisection.py: adaptive's one machine, compiled and as Python with a rule's pieces; its arrays grow
without losing what they hold when a reward source's bisection runs deeper than their first size."""

import dataclasses

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.quadrature import bisection as b
from mcquad.quadrature.kernels import STACK


@pytest.fixture(params=["trapezoid", "simpson"])
def python_rule(request):
    rule = dataclasses.replace(q.get_rule(request.param), name=f"{request.param}_bisection_py", code=None,
                               uniform=None, adaptive=None)
    yield request.param, rule


@pytest.mark.parametrize("tol", [0.0, 1e-3, 0.5])
def test_python_single_is_the_compiled_single(python_rule, tol):
    name, rule = python_rule
    rng = np.random.default_rng(4)
    for r in (rng.normal(size=n) for n in (1, 2, 3, 6, 65, 300)):
        for mode, accept in enumerate(rule.accept_modes[:2]):
            want = q.adaptive(r, tol, rule=name, accept=accept)
            value, piv = b.python_single(rule, r, tol, 1.0, 1.0, mode)
            assert value == want.value and piv.tolist() == want.pivots.tolist(), (name, len(r), accept)


def test_grown_keeps_the_open_intervals_and_the_set_aside_ones():
    wi, wf, li, lv, stt, req = b.lazy_state(10)
    wi[:] = np.arange(wi.size).reshape(wi.shape)
    wf[:] = np.arange(wf.size).reshape(wf.shape) / 2
    stt[b.NWAIT] = 3
    wi2, wf2, li2, lv2, stt2, req2 = b.grown(wi, wf, li, lv, stt, req)
    assert wi2.shape == (4, 2 * STACK) and wf2.shape == (5, 2 * STACK) and li2.shape[1] == 2 * li.shape[1]
    assert np.array_equal(wi2[:, :STACK], wi) and np.array_equal(wf2[:, :STACK], wf)
    assert np.array_equal(wi2[:, -3:], wi[:, -3:]) and np.array_equal(wf2[:, -3:], wf[:, -3:])  # at the far end
    assert stt2 is stt and len(lv2) == 2 * len(lv) and len(req2) == 2 * len(req)


@pytest.mark.parametrize("rule", ["trapezoid", "simpson"])
def test_a_source_deeper_than_the_first_arrays_gives_the_array_path(rule):
    # every point observed (tol 0) on long noisy trajectories: far more leaves and requests than the
    # 64 entries lazy_state starts with, so the walk grows its arrays several times
    rng = np.random.default_rng(9)
    ts = [rng.normal(size=n) for n in (5000, 1, 700)]
    seen = []

    def fn(traj, idx):
        seen.extend(zip(traj.tolist(), idx.tolist()))
        return np.array([ts[s][i] for s, i in zip(traj, idx)])

    for tol in (0.0, 1e-4):
        seen.clear()
        src = q.CallbackSource([len(x) for x in ts], fn)
        got = q.adaptive_many(src, tol, rule=rule)
        want = q.adaptive_many(ts, tol, rule=rule)
        assert got.values.tolist() == want.values.tolist() and got.n_points.tolist() == want.n_points.tolist()
        assert len(seen) == len(set(seen)) == int(want.n_points.sum())
