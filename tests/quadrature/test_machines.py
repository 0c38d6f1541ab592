"""The samplers' state machines on random trajectories: a reward source gives the array path's values
and counts bitwise, reading each charged point once; every sampler at its finest setting gives the
full-grid value G, terminal jumps included."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcquad import quadrature as q

RULES = ["trapezoid", "simpson"]


@st.composite
def trajectory_sets(draw):
    """1-6 trajectories of 1-300 samples: smooth, noisy or constant, some ending in a jump."""
    S = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(S):
        L = int(draw(st.integers(1, 300)))
        kind = draw(st.sampled_from(["smooth", "noise", "constant", "walk"]))
        t = np.arange(L)
        if kind == "smooth":
            r = np.sin(t / rng.uniform(3, 60)) * rng.uniform(0.1, 10)
        elif kind == "noise":
            r = rng.normal(size=L)
        elif kind == "walk":
            r = np.cumsum(rng.normal(size=L))
        else:
            r = np.full(L, rng.uniform(-3, 3))
        if L > 1 and draw(st.booleans()):
            r[-1] += rng.uniform(-5, 5)  # a terminal jump
        out.append(r)
    return out


def _samplers(rule):
    """(name, many(ts, finest), kwargs of a coarse setting)."""
    return [
        ("adaptive", lambda ts, x: q.adaptive_many(ts, x, rule=rule), [0.0, 1e-3, 0.3, 5.0]),
        ("adaptive-coarse", lambda ts, x: q.adaptive_many(ts, x, rule=rule, accept="coarse"), [0.0, 1e-2, 1.0]),
        ("global", lambda ts, x: q.global_adaptive_many(ts, max_points=x, rule=rule), [3, 5, 17, 64, 10**6]),
        ("global-tol", lambda ts, x: q.global_adaptive_many(ts, tol=x, rule=rule), [0.0, 1e-3, 0.5]),
        ("causal", lambda ts, x: q.causal_many(ts, x, rule=rule), [0.0, 1e-3, 0.5]),
        ("neighbour", lambda ts, x: q.neighbour_many(ts, max_points=x, rule=rule), [2, 3, 9, 40, 10**6]),
        ("uniform", lambda ts, x: q.uniform_many(ts, x, rule=rule), [1, 2, 7, 64]),
        ("fixed", lambda ts, x: q.fixed_many(ts, np.arange(0, 400, x), rule=rule), [1, 3, 50]),
    ]


def _lazy(ts):
    seen = []

    def fn(traj, idx):
        seen.extend(zip(traj.tolist(), idx.tolist()))
        return np.array([ts[s][k] for s, k in zip(traj, idx)])

    return q.CallbackSource([len(r) for r in ts], fn), seen


def _check_lazy_equals_arrays(ts, rule):
    for name, many, params in _samplers(rule):
        for x in params:
            want_v, want_n = many(ts, x)
            src, seen = _lazy(ts)
            got_v, got_n = many(src, x)
            assert np.array_equal(got_v, want_v) and np.array_equal(got_n, want_n), (name, x)
            assert len(seen) == len(set(seen)) == int(want_n.sum()), (name, x)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ts=trajectory_sets(), rule=st.sampled_from(RULES))
def test_a_reward_source_gives_the_array_path_bitwise(ts, rule):
    _check_lazy_equals_arrays(ts, rule)


@pytest.fixture(params=RULES)
def python_rule(request):
    """A built-in rule registered again without its compiled kernels: the machines run in Python."""
    rule = q.register_rule(dataclasses.replace(q.get_rule(request.param), name=f"{request.param}_machine_py",
                                               code=None, uniform=None, adaptive=None))
    yield request.param, rule.name
    del q.RULES[rule.name]


def test_a_rule_in_python_runs_the_same_machines(python_rule):
    compiled, python = python_rule
    rng = np.random.default_rng(5)
    ts = [rng.normal(size=n) for n in (1, 2, 5, 140)] + [np.sin(np.arange(257) / 9.0)]
    for (name, many_c, params), (_, many_p, _) in zip(_samplers(compiled), _samplers(python)):
        for x in params[:3]:
            vc, nc = many_c(ts, x)
            vp, np_ = many_p(ts, x)
            assert np.array_equal(vc, vp) and np.array_equal(nc, np_), (name, x)
            src, seen = _lazy(ts)
            vl, nl = many_p(src, x)
            assert np.array_equal(vl, vc) and np.array_equal(nl, nc), (name, x)
            assert len(seen) == len(set(seen)) == int(nc.sum()), (name, x)


def _finest(rule, gamma):
    """Every sampler at its finest setting, one trajectory."""
    kw = {"rule": rule, "gamma": gamma}
    return [
        ("adaptive", lambda r: q.adaptive(r, 0.0, **kw)),
        ("global", lambda r: q.global_adaptive(r, max_points=len(r) + 2, **kw)),
        ("global-tol", lambda r: q.global_adaptive(r, tol=0.0, max_points=10**9, **kw)),
        ("causal", lambda r: q.causal(r, 0.0, **kw)),
        ("neighbour", lambda r: q.neighbour(r, max_points=max(2, len(r)), **kw)),
        ("neighbour-cubic", lambda r: q.neighbour(r, max_points=max(2, len(r)), gamma=gamma)),
        ("uniform", lambda r: q.uniform(r, 1, **kw)),
        ("fixed", lambda r: q.fixed(r, np.arange(len(r)), **kw)),
    ]


@settings(max_examples=40, deadline=None)
@given(ts=trajectory_sets(), rule=st.sampled_from(RULES), gamma=st.sampled_from([1.0, 0.97]))
def test_every_sampler_at_its_finest_setting_is_the_full_grid_value(ts, rule, gamma):
    for r in ts:
        G = q.full(r, gamma=gamma)
        for name, call in _finest(rule, gamma):
            res = call(r)
            assert res.n_points == len(r) and np.array_equal(res.pivots, np.arange(len(r))), name
            scale = np.abs(r).sum() + 1.0
            assert abs(res.value - G) <= 1e-12 * scale, (name, res.value, G)
