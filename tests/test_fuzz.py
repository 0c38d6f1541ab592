"""Hypothesis fuzzing of the quadrature functions, TrajectorySet.load, the command line and spec files.

Quadrature: every name of ``mcquad.quadrature.__all__`` is fuzzed (``test_every_public_name_is_fuzzed``
holds the list to it): on valid input the samplers equal the slow references of
:mod:`mcquad.testing.reference` and their batch forms the single calls, on arrays and on reward
sources; on any input only mcquad's one-line errors are raised.  On valid input
(finite rewards whose integral is representable, h integer >= 1, tol >= 0,
dt > 0 finite, gamma in (0, 1]) the value is finite and the pivots are a
sorted subset of the indices holding 0 and L-1.  Loading a randomly damaged
directory either gives a whole set or raises DataError.  Any command line or
spec file exits 0, or 2 with one line on stderr, and writes nothing outside --out.

A small example budget runs in the normal suite; ``-m slow`` runs a long one.
Nothing may hang: a watchdog ends the process (with tracebacks) if one test
takes far longer than it should, since compiled loops cannot be interrupted.
"""

from __future__ import annotations

import faulthandler
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from mcquad import quadrature as q  # noqa: E402
from mcquad.errors import DataError, InvalidArgument  # noqa: E402
from mcquad.testing.specs import cartpole_sweep  # noqa: E402
from mcquad.trajectories import TrajectorySet, seal_meta  # noqa: E402

# The suite's run is derandomized (the same examples every run, so a failure is reproducible and
# CI is not a lottery); the slow run (-m slow) explores afresh each time.
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                database=None, derandomize=True)
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                database=None)
WATCHDOG_S = 300  # per test; the fast budget takes seconds


@pytest.fixture(autouse=True)
def watchdog():
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module", autouse=True)
def warm():
    """Load the compiled kernels once, so the examples time the work, not the loading."""
    r = np.linspace(0, 1, 9)
    q.full(r), q.uniform(r, 2), q.adaptive(r, 0.1), q.adaptive(r, 0.1, accept="coarse")
    q.full_many([r, r[:3]]), q.uniform_many([r], 2), q.adaptive_many([r], 0.1)
    q.uniform_many_hs([r], [1, 3]), q.adaptive_many_tols([r], [0.0, 1.0])


# -- strategies --------------------------------------------------------------------------------

BOUND = 1e150  # |r| and dt up to this keep dt * L * |r| representable
any_float = st.floats(allow_nan=True, allow_infinity=True)
valid_reward = st.floats(-BOUND, BOUND, allow_nan=False, allow_infinity=False)
special = st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e150, -1e150, 1.0, -1.0])


F32 = 2.0 ** 100  # float32 rewards up to this (float32 max is about 2 ** 128)
valid_f32 = st.floats(-F32, F32, width=32)


def arrays(elements, elements32, min_size=0, max_size=60):
    return st.sampled_from([np.float64, np.float32]).flatmap(lambda dt: hnp.arrays(
        dt, st.integers(min_size, max_size), elements=elements if dt == np.float64 else elements32))


valid_rewards = arrays(st.one_of(valid_reward, special), valid_f32, min_size=1)
junk_rewards = st.one_of(
    arrays(any_float, st.floats(width=32)), arrays(valid_reward, valid_f32, max_size=0),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=3, max_side=4)),
    hnp.arrays(st.sampled_from([np.int64, np.bool_, np.uint8]), st.integers(0, 20)),
    st.lists(st.one_of(any_float, st.integers(-10, 10), st.text(max_size=2), st.none()), max_size=10),
    st.none(), st.text(max_size=5), any_float, st.just(np.array([None, 1.0], dtype=object)))
rewards_any = st.one_of(valid_rewards, junk_rewards)

valid_h = st.one_of(st.integers(1, 200), st.integers(1, 10).map(float), st.just(np.int32(3)))
h_any = st.one_of(valid_h, st.integers(-5, 0), any_float, st.booleans(), st.none(), st.text(max_size=3),
                  st.integers(2**62, 2**70))
valid_tol = st.one_of(st.floats(0, 1e300), st.just(math.inf), st.integers(0, 1000), special.map(abs))
tol_any = st.one_of(valid_tol, any_float, st.booleans(), st.none(), st.text(max_size=3), st.just([0.5]))
valid_dt = st.one_of(st.floats(1e-300, BOUND), special.filter(lambda x: x > 0), st.integers(1, 100))
dt_any = st.one_of(valid_dt, any_float, st.just(0), st.booleans(), st.none(), st.text(max_size=3))
valid_gamma = st.one_of(st.floats(1e-300, 1.0, exclude_min=False), st.just(1.0), st.just(1))
gamma_any = st.one_of(valid_gamma, any_float, st.just(0.0), st.booleans(), st.none(), st.text(max_size=3))
accept_any = st.sampled_from(["fine", "coarse", "Fine", "", None, 1])
rule_any = st.sampled_from(["trapezoid", "simpson?", None, 3])


def _valid_rewards(r) -> bool:
    return (isinstance(r, np.ndarray) and r.ndim == 1 and r.size > 0 and r.dtype in (np.float32, np.float64)
            and bool(np.isfinite(r).all()) and float(np.abs(r).max(initial=0)) <= BOUND)


def _valid_h(h) -> bool:
    return (not isinstance(h, (bool, np.bool_)) and isinstance(h, (int, float, np.integer))
            and math.isfinite(h) and float(h).is_integer() and 1 <= h < 2**63)


def _bounded(x, dt) -> bool:
    """True if ``x`` reads as finite numbers within BOUND and dt is within BOUND: then a result must be finite.

    (Beyond that a finite input can overflow to inf, as numpy.trapezoid does.)"""
    try:
        arr = np.asarray(x, dtype=np.float64) if not isinstance(x, list) else np.concatenate(
            [np.asarray(v, dtype=np.float64).reshape(-1) for v in x] or [np.zeros(0)])
        return bool(np.isfinite(arr).all() and np.abs(arr).max(initial=0) <= BOUND and float(dt) <= BOUND)
    except (TypeError, ValueError):
        return False


def _check_result(res, L):
    assert math.isfinite(res.value)
    p = res.pivots
    assert res.n_points == len(p) and p[0] == 0 and p[-1] == L - 1
    assert np.all(np.diff(p) > 0) and p.dtype.kind == "i"


# -- single-trajectory functions -----------------------------------------------------------------

def _single(r, h, tol, dt, gamma, accept, rule):
    """Any input: only InvalidArgument; whatever is returned is finite (within the bounds) and well formed."""
    bounded = _bounded(r, dt)
    for call in (lambda: q.full(r, dt=dt, gamma=gamma),
                 lambda: q.uniform(r, h, dt=dt, gamma=gamma, rule=rule),
                 lambda: q.adaptive(r, tol, dt=dt, gamma=gamma, accept=accept, rule=rule)):
        try:
            res = call()
        except InvalidArgument:
            continue
        if isinstance(res, float):
            assert math.isfinite(res) or not bounded
        else:
            L = np.asarray(r).reshape(-1).shape[0]
            assert 1 <= res.n_points <= L and res.n_points == len(res.pivots)
            assert res.pivots[0] == 0 and res.pivots[-1] == L - 1 and np.all(np.diff(res.pivots) > 0)
            assert math.isfinite(res.value) or not bounded


def _valid_args_succeed(r, h, tol, dt, gamma, accept):
    """Valid input never raises, and gives finite results."""
    _check_result(q.uniform(r, h, dt=dt, gamma=gamma), len(r))
    _check_result(q.adaptive(r, tol, dt=dt, gamma=gamma, accept=accept), len(r))
    assert math.isfinite(q.full(r, dt=dt, gamma=gamma))


single_args = dict(r=rewards_any, h=h_any, tol=tol_any, dt=dt_any, gamma=gamma_any, accept=accept_any,
                   rule=rule_any)
valid_single_args = dict(r=valid_rewards, h=valid_h, tol=valid_tol, dt=valid_dt, gamma=valid_gamma,
                         accept=st.sampled_from(["fine", "coarse"]))


@FAST
@given(**single_args)
def test_single_only_invalid_argument(r, h, tol, dt, gamma, accept, rule):
    _single(r, h, tol, dt, gamma, accept, rule)


@FAST
@given(**valid_single_args)
def test_single_valid_input_is_finite(r, h, tol, dt, gamma, accept):
    _valid_args_succeed(r, h, tol, dt, gamma, accept)


# -- batch functions ---------------------------------------------------------------------------------

trajectories_any = st.one_of(
    st.lists(valid_rewards, max_size=5), st.lists(rewards_any, max_size=4),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=5), elements=any_float),
    st.none(), st.text(max_size=4), st.integers(), st.just([[1.0, 2.0], "ab"]))
valid_trajectories = st.one_of(
    st.lists(valid_rewards, min_size=0, max_size=5),
    hnp.arrays(np.float64, st.tuples(st.integers(0, 4), st.integers(1, 30)), elements=valid_reward))
seq_any = st.one_of(st.lists(st.one_of(valid_h, h_any), max_size=4), st.lists(valid_tol, max_size=4),
                    h_any, tol_any, st.just(np.array([[1, 2]])))


def _many(t, hs, dt, gamma, accept, must_succeed=False):
    bounded = _bounded(t, dt)
    calls = [lambda: q.full_many(t, dt=dt, gamma=gamma),
             lambda: q.uniform_many(t, hs, dt=dt, gamma=gamma),
             lambda: q.adaptive_many(t, hs, dt=dt, gamma=gamma, accept=accept),
             lambda: q.uniform_many_hs(t, [hs] if must_succeed else hs, dt=dt, gamma=gamma),
             lambda: q.adaptive_many_tols(t, [hs] if must_succeed else hs, dt=dt, gamma=gamma, accept=accept)]
    if must_succeed:  # hs is a valid h or a valid tol: only the calls that take it
        calls = [calls[0]] + ([calls[1], calls[3]] if _valid_h(hs) else []) + [calls[2], calls[4]]
    for call in calls:
        try:
            out = call()
        except InvalidArgument:
            assert not must_succeed, "valid input was refused"
            continue
        values, *counts = out if isinstance(out, tuple) else (out,)
        assert values.dtype == np.float64
        assert np.isfinite(values).all() or not bounded
        if must_succeed:
            assert values.shape[-1] == len(t)
        for c in counts:
            assert c.shape == values.shape and c.dtype.kind == "i" and (c.size == 0 or c.min() >= 1)


@FAST
@given(t=trajectories_any, hs=seq_any, dt=dt_any, gamma=gamma_any, accept=accept_any)
def test_many_only_invalid_argument(t, hs, dt, gamma, accept):
    _many(t, hs, dt, gamma, accept)


@FAST
@given(t=valid_trajectories, hs=st.one_of(valid_h, valid_tol), dt=valid_dt, gamma=valid_gamma,
       accept=st.sampled_from(["fine", "coarse"]))
def test_many_valid_input_is_finite(t, hs, dt, gamma, accept):
    _many(t, hs, dt, gamma, accept, must_succeed=True)


@pytest.mark.parametrize("h", [2**63, 2**70, 1e300])
def test_h_beyond_int64(h):
    # any h >= L - 1 observes just the two ends, so a huge h is valid and exact
    assert q.uniform(np.ones(5), h).n_points == 2
    assert q.uniform_many([np.ones(5)], h)[1].tolist() == [2]


def test_h_hat_only_invalid_argument():
    @FAST
    @given(lengths=st.one_of(hnp.arrays(np.int64, st.integers(0, 5), elements=st.integers(-3, 50)),
                             st.lists(any_float, max_size=3), st.none(), st.text(max_size=2)),
           n=st.one_of(hnp.arrays(np.int64, st.integers(0, 5), elements=st.integers(-3, 50)),
                       st.lists(st.integers(-2, 9), max_size=5), st.none(), any_float))
    def check(lengths, n):
        try:
            q.h_hat(lengths, n)
        except InvalidArgument:
            pass

    check()


# -- every public name of mcquad.quadrature ----------------------------------------------------------
#
# Each name of ``q.__all__`` has a fuzz below (FUZZ maps the name to it; a new public name without
# one fails test_every_public_name_is_fuzzed).  Random valid input must give finite results equal
# to the slow references of mcquad.testing.reference; random invalid input must raise one of
# mcquad's one-line errors (McquadError), never a NumPy, Numba or Python exception.

from mcquad.errors import BudgetExhausted, McquadError  # noqa: E402
from mcquad.testing import reference as ref  # noqa: E402

MODERATE = 1e6  # |r| for the comparisons with the references: no overflow, well scaled
moderate_rewards = hnp.arrays(np.float64, st.integers(1, 40), elements=st.floats(-MODERATE, MODERATE))
moderate_dt = st.sampled_from([1.0, 0.5, 0.01, 3.0])
moderate_gamma = st.sampled_from([1.0, 0.999, 0.9])
rules2 = st.sampled_from(["trapezoid", "simpson"])
any_arg = st.one_of(st.none(), st.booleans(), any_float, st.integers(-2**70, 2**70), st.text(max_size=3),
                    st.lists(st.integers(-3, 3), max_size=3), st.just(np.array([[1, 2]])), st.just(object()))


def _tol_or_none(tol):
    """The valid draws' tol 0.0 as None (no tolerance stop) for the samplers that take either; any other
    value as drawn."""
    return None if isinstance(tol, float) and tol == 0.0 else tol


def _errs_in_one_line(call):
    """``call()``, or None when it raised a McquadError of one line (any other exception fails the test)."""
    try:
        return call()
    except McquadError as e:
        assert str(e) and "\n" not in str(e), repr(e)
        return None


def _close(got, want, r, dt):
    scale = dt * len(r) * (float(np.max(np.abs(r), initial=0.0)) + 1.0)
    assert math.isfinite(got)
    assert abs(got - want) <= 1e-9 * scale, (got, want)


def _uniform_ref(r, h, dt, gamma, rule):
    if rule == "simpson":
        piv = ref.uniform_pivots(len(r), h)
        return ref.composite_simpson(r, piv, dt, gamma), piv
    return ref.uniform(r, h, dt, gamma)


def _adaptive_ref(r, tol, dt, gamma, rule, accept):
    if rule == "simpson":
        return ref.adaptive_simpson(r, tol, dt, gamma, accept)
    return ref.adaptive(r, tol, dt, gamma, accept)


def _fixed_ref(r, pivots, dt, gamma, rule):
    L = len(r)
    piv = sorted({0, L - 1} | {int(p) for p in pivots if 0 < p < L - 1})
    if rule == "simpson":
        return ref.composite_simpson(r, piv, dt, gamma), piv
    return (sum(ref.Q(r, a, b, dt, gamma) for a, b in zip(piv[:-1], piv[1:])) if L > 1 else 0.0), piv


valid_sampler_args = st.fixed_dictionaries({
    "r": moderate_rewards, "dt": moderate_dt, "gamma": moderate_gamma, "rule": rules2,
    "h": st.integers(1, 50), "tol": st.one_of(st.just(0.0), st.floats(1e-6, 1e6)),
    "accept": st.sampled_from(["fine", "coarse"]), "max_points": st.integers(3, 50),
    "min_step": st.integers(1, 5), "pivots": st.lists(st.integers(0, 60), max_size=8, unique=True).map(sorted),
    "parallel": st.booleans()})


def _check_single(name, a):
    """One valid call of the single-trajectory sampler ``name`` against its reference."""
    r, dt, g, rule = a["r"], a["dt"], a["gamma"], a["rule"]
    if name == "full":
        _close(q.full(r, dt=dt, gamma=g), ref.full(r, dt, g), r, dt)
        return
    if name == "uniform":
        res, (want, piv) = q.uniform(r, a["h"], dt=dt, gamma=g, rule=rule), _uniform_ref(r, a["h"], dt, g, rule)
    elif name == "adaptive":
        res = q.adaptive(r, a["tol"], dt=dt, gamma=g, rule=rule, accept=a["accept"])
        want, piv = _adaptive_ref(r, a["tol"], dt, g, rule, a["accept"])
    elif name == "global_adaptive":
        res = q.global_adaptive(r, tol=_tol_or_none(a["tol"]), max_points=a["max_points"], dt=dt, gamma=g, rule=rule)
        want, piv = ref.global_ref(r, _tol_or_none(a["tol"]), a["max_points"], dt, g, rule)
    elif name == "causal":
        res = q.causal(r, a["tol"], dt=dt, gamma=g, rule=rule, min_step=a["min_step"])
        want, piv = ref.causal_ref(r, a["tol"], dt, g, rule, a["min_step"])
    elif name == "fixed":
        res, (want, piv) = q.fixed(r, a["pivots"], dt=dt, gamma=g, rule=rule), _fixed_ref(r, a["pivots"], dt, g,
                                                                                           rule)
    elif name == "neighbour":
        nrule = "cubic" if isinstance(a["accept"], str) and a["accept"] == "fine" else rule
        res = q.neighbour(r, max_points=a["max_points"], tol=_tol_or_none(a["tol"]), dt=dt, gamma=g, rule=nrule)
        want, piv = ref.neighbour_ref(r, max_points=a["max_points"], tol=_tol_or_none(a["tol"]), dt=dt, gamma=g,
                                      rule=nrule)
    else:
        raise AssertionError(name)
    assert isinstance(res, q.QuadResult)
    assert res.pivots.tolist() == list(piv), name
    assert res.n_points == len(piv)
    _close(res.value, want, r, dt)


SINGLE_OF = {"full_many": "full", "uniform_many": "uniform", "adaptive_many": "adaptive",
             "global_adaptive_many": "global_adaptive", "causal_many": "causal", "fixed_many": "fixed",
             "neighbour_many": "neighbour"}


def _many_call(name, t, a):
    kw = dict(dt=a["dt"], gamma=a["gamma"], parallel=a["parallel"])
    rule = a["rule"]
    if name == "full_many":
        return q.full_many(t, **kw)
    if name == "uniform_many":
        return q.uniform_many(t, a["h"], rule=rule, **kw)
    if name == "adaptive_many":
        return q.adaptive_many(t, a["tol"], rule=rule, accept=a["accept"], **kw)
    if name == "uniform_many_hs":
        return q.uniform_many_hs(t, [a["h"], 1], rule=rule, **kw)
    if name == "adaptive_many_tols":
        return q.adaptive_many_tols(t, [a["tol"], 0.0], rule=rule, accept=a["accept"], **kw)
    if name == "global_adaptive_many":
        return q.global_adaptive_many(t, tol=_tol_or_none(a["tol"]), max_points=a["max_points"], rule=rule, **kw)
    if name == "causal_many":
        return q.causal_many(t, a["tol"], rule=rule, min_step=a["min_step"], **kw)
    if name == "fixed_many":
        return q.fixed_many(t, a["pivots"], rule=rule, **kw)
    if name == "neighbour_many":
        nrule = "cubic" if isinstance(a["accept"], str) and a["accept"] == "fine" else rule
        return q.neighbour_many(t, max_points=a["max_points"], tol=_tol_or_none(a["tol"]), rule=nrule, **kw)
    raise AssertionError(name)


def _single_call(name, r, a):
    """The single call that ``_many_call(name, [r, ...], a)`` equals trajectory by trajectory."""
    kw = dict(dt=a["dt"], gamma=a["gamma"])
    rule = a["rule"]
    if name == "full_many":
        return q.full(r, **kw)
    if name in ("uniform_many", "uniform_many_hs"):
        return q.uniform(r, a["h"], rule=rule, **kw).value
    if name in ("adaptive_many", "adaptive_many_tols"):
        return q.adaptive(r, a["tol"], rule=rule, accept=a["accept"], **kw).value
    if name == "global_adaptive_many":
        return q.global_adaptive(r, tol=_tol_or_none(a["tol"]), max_points=a["max_points"], rule=rule, **kw).value
    if name == "causal_many":
        return q.causal(r, a["tol"], rule=rule, min_step=a["min_step"], **kw).value
    if name == "fixed_many":
        return q.fixed(r, a["pivots"], rule=rule, **kw).value
    nrule = "cubic" if isinstance(a["accept"], str) and a["accept"] == "fine" else rule
    return q.neighbour(r, max_points=a["max_points"], tol=_tol_or_none(a["tol"]), rule=nrule, **kw).value


def _check_many(name, a, extra, lazy):
    """A valid batch call over [r, *extra] (arrays or a CallbackSource): each value equal to the single
    call's (itself checked against its reference by the single fuzz)."""
    t = [a["r"], *extra]
    src = t
    if lazy:
        flat, offsets = np.concatenate(t), np.cumsum([0] + [len(x) for x in t])
        src = q.CallbackSource([len(x) for x in t], lambda tr, idx: flat[offsets[tr] + idx])
    out = _many_call(name, src, a)
    values = out if name == "full_many" else out.values
    if name != "full_many":
        assert isinstance(out, q.Batch) and out.n_points.shape == values.shape
    first = values[0] if values.ndim == 2 else values
    assert np.isfinite(values).all()
    for s, r in enumerate(t):
        assert first[s] == _single_call(name, r, a), (name, s)


SINGLE_SAMPLERS = ["full", "uniform", "adaptive", "global_adaptive", "causal", "fixed", "neighbour"]
BATCH_SAMPLERS = sorted(SINGLE_OF) + ["uniform_many_hs", "adaptive_many_tols"]


@FAST
@given(name=st.sampled_from(SINGLE_SAMPLERS), a=valid_sampler_args)
def test_all_single_samplers_equal_their_references(name, a):
    _check_single(name, a)


@FAST
@given(name=st.sampled_from(BATCH_SAMPLERS), a=valid_sampler_args,
       extra=st.lists(moderate_rewards, max_size=2), lazy=st.booleans())
def test_all_batch_samplers_equal_the_single_calls(name, a, extra, lazy):
    _check_many(name, a, extra, lazy)


any_sampler_args = st.fixed_dictionaries({
    "r": st.one_of(rewards_any, trajectories_any), "dt": st.one_of(dt_any, any_arg),
    "gamma": st.one_of(gamma_any, any_arg), "rule": st.one_of(rule_any, any_arg, st.just("cubic")),
    "h": st.one_of(h_any, any_arg), "tol": st.one_of(tol_any, any_arg), "accept": st.one_of(accept_any, any_arg),
    "max_points": st.one_of(h_any, any_arg), "min_step": st.one_of(h_any, any_arg),
    "pivots": st.one_of(st.lists(st.integers(-3, 60), max_size=6), any_arg, st.just([3, 1])),
    "parallel": st.one_of(st.booleans(), any_arg)})

SAMPLERS = SINGLE_SAMPLERS + BATCH_SAMPLERS


def _any_call(name, a):
    """``name`` on arbitrary arguments, the sweep forms with their list argument given as drawn."""
    r, kw = a["r"], dict(dt=a["dt"], gamma=a["gamma"])
    calls = {
        "full": lambda: q.full(r, **kw), "uniform": lambda: q.uniform(r, a["h"], rule=a["rule"], **kw),
        "adaptive": lambda: q.adaptive(r, a["tol"], rule=a["rule"], accept=a["accept"], **kw),
        "global_adaptive": lambda: q.global_adaptive(r, tol=a["tol"], max_points=a["max_points"], rule=a["rule"],
                                                     **kw),
        "causal": lambda: q.causal(r, a["tol"], rule=a["rule"], min_step=a["min_step"], **kw),
        "fixed": lambda: q.fixed(r, a["pivots"], rule=a["rule"], **kw),
        "neighbour": lambda: q.neighbour(r, max_points=a["max_points"], tol=a["tol"], rule=a["rule"], **kw),
        "uniform_many_hs": lambda: q.uniform_many_hs(r, a["h"], rule=a["rule"], parallel=a["parallel"], **kw),
        "adaptive_many_tols": lambda: q.adaptive_many_tols(r, a["tol"], rule=a["rule"], parallel=a["parallel"],
                                                           **kw),
    }
    if name in calls:
        return calls[name]()
    return _many_call(name, r, a)


@FAST
@given(name=st.sampled_from(SAMPLERS), a=any_sampler_args)
def test_all_samplers_on_any_input_give_a_result_or_one_line_error(name, a):
    out = _errs_in_one_line(lambda: _any_call(name, a))
    if out is not None and _bounded(a["r"], a["dt"] if isinstance(a["dt"], (int, float)) else 1.0):
        values = out if isinstance(out, (float, np.ndarray)) else out[0]
        assert np.all(np.isfinite(values))


@FAST
@given(lengths=st.one_of(hnp.arrays(np.int64, st.integers(1, 5), elements=st.integers(1, 50))),
       data=st.data())
def test_h_hat_equals_the_mean_step(lengths, data):
    n = np.array([data.draw(st.integers(1 if L == 1 else 2, L)) for L in lengths], np.int64)
    steps = [(L - 1) / (k - 1) for L, k in zip(lengths.tolist(), n.tolist()) if L > 1]
    got = q.h_hat(lengths, n)
    assert (math.isnan(got) and not steps) or got == pytest.approx(sum(steps) / len(steps), rel=1e-12)


@FAST
@given(value=any_arg, n=any_arg, pivots=st.one_of(hnp.arrays(np.int64, st.integers(0, 5)), any_arg))
def test_result_types_name_what_they_hold(value, n, pivots):
    p = np.asarray(pivots if isinstance(pivots, np.ndarray) else [0], np.int64).copy()
    res = q.QuadResult(value, n, p)
    assert tuple(res) == (value, n, p) and res.value is value and not res.pivots.flags.writeable
    b = q.Batch(value, n)
    assert tuple(b) == (value, n) and (b.values, b.n_points) == (value, n)


@FAST
@given(name=st.one_of(st.text(max_size=10), any_arg, st.sampled_from(["trapezoid", "simpson"])))
def test_rule_registry_lookups(name):
    got = _errs_in_one_line(lambda: q.get_rule(name))
    assert (got is q.RULES[name]) if got is not None else (not isinstance(name, str) or name not in q.RULES)
    assert set(q.RULES) >= {"trapezoid", "simpson"} and all(isinstance(v, q.Rule) for v in q.RULES.values())


@FAST
@given(obj=st.one_of(any_arg, st.sampled_from(["trapezoid", "simpson"])), replace=st.booleans())
def test_register_rule_refuses_what_is_not_a_new_rule(obj, replace):
    before = dict(q.RULES)
    rule = q.RULES[obj] if isinstance(obj, str) and obj in q.RULES else obj
    got = _errs_in_one_line(lambda: q.register_rule(rule, replace=replace))
    if isinstance(rule, q.Rule):  # an existing rule: refused unless replaced by itself
        assert (got is rule) == replace
        q.RULES.update(before)
    else:
        assert got is None
    assert q.RULES == before


@FAST
@given(t=st.one_of(valid_trajectories, trajectories_any), traj=st.lists(st.integers(-2, 6), max_size=5),
       idx=st.lists(st.integers(-2, 40), max_size=5))
def test_array_source_reads_what_it_holds(t, traj, idx):
    src = _errs_in_one_line(lambda: q.ArraySource(t))
    if src is None:
        return
    assert isinstance(src, q.RewardSource)
    n = min(len(traj), len(idx))
    tr, ix = np.array(traj[:n], np.int64), np.array(idx[:n], np.int64)
    got = _errs_in_one_line(lambda: src.values(tr, ix))
    ok = all(0 <= s < len(src) and 0 <= i < src.lengths[s] for s, i in zip(tr, ix))
    assert (got is not None) == ok
    if ok:
        assert got.tolist() == [float(src.rewards[src.offsets[s] + i]) for s, i in zip(tr, ix)]


@FAST
@given(lengths=st.one_of(st.lists(st.integers(1, 30), max_size=4), any_arg),
       fn=st.sampled_from(["sum", "bad shape", "text", "not callable"]),
       cap=st.one_of(st.none(), st.integers(-1, 20), any_arg), tol=st.floats(0, 10))
def test_callback_source_computes_only_what_is_read(lengths, fn, cap, tol):
    calls = []

    def f(traj, idx):
        calls.append(len(idx))
        if fn == "bad shape":
            return np.zeros(len(idx) + 1)
        if fn == "text":
            return ["x"] * len(idx)
        return np.sin(traj + 0.1 * idx)

    src = _errs_in_one_line(lambda: q.CallbackSource(lengths, f if fn != "not callable" else 3,
                                                     max_evaluations=cap))
    if src is None:
        return
    assert isinstance(src, q.RewardSource)
    try:
        values, n = q.adaptive_many(src, tol)
    except BudgetExhausted:
        assert src.max_evaluations is not None and src.n_evaluations <= src.max_evaluations
        return
    except InvalidArgument as e:
        assert fn in ("bad shape", "text") and "\n" not in str(e)
        return
    assert fn == "sum" or not calls
    want = q.adaptive_many([np.sin(s + 0.1 * np.arange(L)) for s, L in enumerate(src.lengths)], tol)
    assert values.tolist() == want.values.tolist() and n.tolist() == want.n_points.tolist()
    assert src.n_evaluations == sum(calls) <= int(np.sum(src.lengths))


def _fuzzed_by():
    """Public name -> the fuzz test(s) that cover it."""
    samplers = {n: "test_all_samplers_on_any_input_give_a_result_or_one_line_error" for n in SAMPLERS}
    return {**samplers, "h_hat": "test_h_hat_equals_the_mean_step",
            "QuadResult": "test_result_types_name_what_they_hold", "Batch": "test_result_types_name_what_they_hold",
            "RULES": "test_rule_registry_lookups", "get_rule": "test_rule_registry_lookups",
            "Rule": "test_register_rule_refuses_what_is_not_a_new_rule",
            "register_rule": "test_register_rule_refuses_what_is_not_a_new_rule",
            "ArraySource": "test_array_source_reads_what_it_holds",
            "RewardSource": "test_array_source_reads_what_it_holds",
            "CallbackSource": "test_callback_source_computes_only_what_is_read"}


def test_every_public_name_is_fuzzed():
    fuzzed = _fuzzed_by()
    assert set(fuzzed) == set(q.__all__), set(q.__all__) ^ set(fuzzed)
    assert all(callable(globals()[t]) for t in fuzzed.values())


# -- damaged directories ----------------------------------------------------------------------------

def _json_values():
    return st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), any_float,
                                  st.text(max_size=4)),
                        lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.text(max_size=4), c,
                                                                                       max_size=3)),
                        max_leaves=8)


FILES = ["rewards.npy", "offsets.npy", "seeds.npy", "meta.json"]
damage = st.one_of(
    st.tuples(st.just("truncate"), st.sampled_from(FILES), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.sampled_from(FILES), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("append"), st.sampled_from(FILES), st.binary(min_size=1, max_size=40)),
    st.tuples(st.just("replace"), st.sampled_from(FILES), st.binary(max_size=200)),
    st.tuples(st.just("delete"), st.sampled_from(FILES)),
    st.tuples(st.just("dir"), st.sampled_from(FILES)),
    st.tuples(st.just("meta"), st.sampled_from(["format", "format_version", "sha256", "dt", "n_trajectories",
                                                "dtype", "env_id"]), _json_values()),
    st.tuples(st.just("metajson"), _json_values()),
    # a key edited and the metadata checksum fixed, so only the schema stands in the way
    st.tuples(st.just("sealed"), st.sampled_from(["format_version", "sha256", "dt", "n_trajectories", "dtype"]),
              _json_values()),
    # a valid .npy of another shape/dtype, with its checksum fixed, so only its content is wrong
    st.tuples(st.just("array"), st.sampled_from(FILES[:3]),
              hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.bool_, np.complex64]),
                         hnp.array_shapes(min_dims=0, max_dims=2, max_side=6))))


def _apply(root: Path, d) -> None:
    try:
        _apply1(root, d)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, IndexError):
        pass  # this damage does not apply after an earlier one (e.g. the file is gone)


def _apply1(root: Path, d) -> None:
    kind, *args = d
    if kind in ("truncate", "flip", "append", "replace", "delete", "dir"):
        f = root / args[0]
        data = f.read_bytes()
        if kind == "truncate":
            f.write_bytes(data[:int(args[1] * len(data))])
        elif kind == "flip" and data:
            b = bytearray(data)
            b[min(int(args[1] * len(b)), len(b) - 1)] ^= args[2]
            f.write_bytes(bytes(b))
        elif kind == "append":
            f.write_bytes(data + args[1])
        elif kind == "replace":
            f.write_bytes(args[1])
        elif kind == "delete":
            f.unlink()
        elif kind == "dir":
            f.unlink()
            f.mkdir()
    elif kind == "meta":
        meta = json.loads((root / "meta.json").read_text())
        meta[args[0]] = args[1]
        (root / "meta.json").write_text(json.dumps(meta))
    elif kind == "sealed":
        meta = json.loads((root / "meta.json").read_text())
        meta[args[0]] = args[1]
        (root / "meta.json").write_text(json.dumps(seal_meta(meta)))
    elif kind == "metajson":
        (root / "meta.json").write_text(json.dumps(args[0]))
    elif kind == "array":
        import hashlib

        np.save(root / args[0], args[1], allow_pickle=False)
        meta = json.loads((root / "meta.json").read_text())
        meta["sha256"][args[0][:-4]] = hashlib.sha256((root / args[0]).read_bytes()).hexdigest()
        (root / "meta.json").write_text(json.dumps(seal_meta(meta)))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    rng = np.random.default_rng(1)
    ts = TrajectorySet.from_list([rng.normal(size=n) for n in (4, 1, 9)], dt=0.5, meta={"env_id": "fuzz"})
    return ts.save(tmp_path_factory.mktemp("pristine") / "set")


def _load_damaged(pristine: Path, damages, verify: bool):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "set"
        shutil.copytree(pristine, root)
        for d in damages:
            _apply(root, d)
        try:
            ts = TrajectorySet.load(root, verify=verify)
        except DataError:
            return
        # whatever loads is a whole, consistent set
        assert len(ts.offsets) == len(ts) + 1 and ts.offsets[-1] == len(ts.rewards)
        assert math.isfinite(ts.dt) and ts.dt > 0
        for s in range(len(ts)):
            assert len(ts[s]) >= 1


def _damage_test(settings_):
    @settings_
    @given(damages=st.lists(damage, min_size=1, max_size=3), verify=st.booleans())
    def check(pristine, damages, verify):
        _load_damaged(pristine, damages, verify)

    return check


def test_load_damaged_directories_only_data_error(pristine):
    _damage_test(FAST)(pristine)


# -- long runs ---------------------------------------------------------------------------------------

@pytest.mark.slow
def test_long_fuzz_quadrature_and_loaders(pristine):
    SLOW(given(**single_args)(test_single_only_invalid_argument.hypothesis.inner_test))()
    SLOW(given(**valid_single_args)(test_single_valid_input_is_finite.hypothesis.inner_test))()
    SLOW(given(t=trajectories_any, hs=seq_any, dt=dt_any, gamma=gamma_any, accept=accept_any)(
        test_many_only_invalid_argument.hypothesis.inner_test))()
    SLOW(given(name=st.sampled_from(SINGLE_SAMPLERS), a=valid_sampler_args)(
        test_all_single_samplers_equal_their_references.hypothesis.inner_test))()
    SLOW(given(name=st.sampled_from(BATCH_SAMPLERS), a=valid_sampler_args, extra=st.lists(moderate_rewards, max_size=2),
               lazy=st.booleans())(test_all_batch_samplers_equal_the_single_calls.hypothesis.inner_test))()
    SLOW(given(name=st.sampled_from(SAMPLERS), a=any_sampler_args)(
        test_all_samplers_on_any_input_give_a_result_or_one_line_error.hypothesis.inner_test))()
    _damage_test(SLOW)(pristine)


# -- the command line and spec files -------------------------------------------------------------------
#
# Any command line, any spec file: exit 0, or exit 2 with exactly one line on stderr; never a
# traceback (an exception out of main), and nothing written outside --out (the inputs included).
# Pools mix cheap valid values with invalid ones; valid but costly values (a million starts) are
# left out, so a run stays within seconds.

FUZZ_SPEC = cartpole_sweep("fuzz", seed=1, trials=2, n_starts=3, budget_base=100, refine=2,
                           methods=[{"name": "uniform", "values": [1, 8]}])

bad_ints = st.sampled_from(["0", "-1", "2.5", "x", "", "1e3", str(2**63), str(10**30), "nan", "٣"])
bad_floats = st.sampled_from(["-1", "nan", "inf", "-inf", "1e300", "2.5", "x", "", "1e-320"])
paths = st.sampled_from(["file", "file/below", "../outside", "/proc/mcquad-fuzz", "", ".", "data",
                         "out/../data", "/dev/null", "-"])
words = st.sampled_from(["", "x", "nope", "../x", "a b", "é", "--quiet", "=", "1", "null"])


def _v(valid, bad):
    """Mostly a valid value (so that runs get far), sometimes a bad one."""
    bad = bad if not isinstance(bad, list) else st.sampled_from(bad)
    return st.tuples(st.integers(0, 9), st.sampled_from(valid), bad).map(lambda t: t[1] if t[0] < 8 else t[2])


def _opt(name, values, required=False):
    """``[name, value]``, or nothing: mostly there if ``required``, a third of the time if not."""
    keep = 9 if required else 3
    return st.tuples(st.integers(0, 9), values).map(lambda t: [name, t[1]] if t[0] < keep else [])


def _flag(name):
    return st.integers(0, 9).map(lambda k: [name] if k < 3 else [])


def _cmd(*pieces):
    return st.tuples(*pieces).map(lambda t: [x for p in t for x in (p if isinstance(p, list) else [p])])


out_path = _v(["out", "out/sub", "out"], paths)
estimate_argv = _cmd(st.just("estimate"), _v(["data"], ["missing", "file", "out", ""]),
                     _opt("--method", _v(["uniform", "adaptive", "global", "causal"],
                                         ["shared", "auto", "nope", ""])),
                     _opt("--param", _v(["1", "2", "4", "0.5", "8"], bad_floats), required=True),
                     _opt("--budget", _v(["50", "100", "1000"], bad_ints), required=True),
                     _opt("--trials", _v(["1", "3"], bad_ints)), _opt("--seed", _v(["0", "7"], bad_ints)),
                     _opt("--gamma", _v(["1", "0.9"], st.one_of(bad_floats, st.just("0")))),
                     _opt("--rule", _v(["trapezoid", "simpson"], ["nope"])),
                     _opt("--accept", _v(["fine", "coarse"], ["nope"])), _flag("--quiet"))
collect_argv = _cmd(st.just("collect"),
                    _v(["mcquad/CartPole-v0", "mcquad/MountainCar-v0"],
                       ["mcquad/Nope-v0", "CartPole-v1", ""]),
                    _opt("--policy", _v(["cartpole/drop", "cartpole/balance", "mountaincar/energy"],
                                        ["nope/x", ""]), required=True),
                    _opt("--n-starts", _v(["1", "2", "3"], bad_ints), required=True),
                    _opt("--refine", _v(["1", "2"], ["0", "-3", "x", str(2**70)])),
                    _opt("--horizon", _v(["5", "40"], bad_ints)), _opt("--seed0", _v(["0", "5"], bad_ints)),
                    _opt("--env-kwarg", _v(["refine=2", "reward=smooth"],
                                           ["refine=0", "reward=nope", "horizon=5", "nope=1", "refine", "=1",
                                            "refine=1e999"])),
                    _opt("--engine", _v(["serial"], ["joblib", "nope"])), _opt("--jobs", _v(["1"], bad_ints)),
                    _opt("--address", words), _opt("--out", out_path, required=True), _flag("--force"),
                    st.just("--quiet"))
sweep_argv = _cmd(st.just("sweep"), _v(["spec.toml"], ["missing.toml", "file", "nope-spec", ""]),
                  _opt("--out", out_path, required=True), _opt("--data-dir", _v(["out/cache"], paths)),
                  _flag("--force"), _flag("--quick"), _opt("--jobs", _v(["1"], bad_ints)),
                  _opt("--address", words),
                  st.just(["--engine", "serial", "--quiet"]))
other_argv = st.one_of(_cmd(st.just("plot"), _v(["out"], paths)),
                       _cmd(st.just("import-minari"), words, _opt("--out", out_path)),
                       _cmd(st.just("export-minari"), _v(["data"], paths), _opt("--dataset-id", words)),
                       st.lists(words, max_size=3),
                       _cmd(st.just("reproduce"), words, _opt("--n-starts", bad_ints),
                            _opt("--out", out_path)))
any_argv = st.one_of(estimate_argv, collect_argv, sweep_argv, other_argv)


@pytest.fixture(scope="module")
def cli_inputs(tmp_path_factory) -> Path:
    """The inputs every fuzzed command sees: a small set ``data``, a file ``file``, a spec ``spec.toml``."""
    root = tmp_path_factory.mktemp("cli-inputs")
    rng = np.random.default_rng(0)
    ts = TrajectorySet.from_list([rng.normal(size=n) for n in (40, 3, 25)], meta={"env_id": "fuzz"})
    ts.save(root / "data")
    (root / "file").write_text("a user's file\n")
    (root / "spec.toml").write_text(FUZZ_SPEC)
    return root


def _snapshot(root: Path, skip: Path | None) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        if skip is not None and (p == skip or skip in p.parents):
            continue
        out[str(p.relative_to(root))] = None if p.is_dir() else p.read_bytes()
    return out


def _out_of(argv: list[str], cwd: Path) -> Path | None:
    for flag in ("--out",):
        if flag in argv and argv.index(flag) + 1 < len(argv):
            v = argv[argv.index(flag) + 1]
            return Path(os.path.normpath(cwd / v)) if v else None
    return None


def run_cli(argv: list[str], inputs: Path, spec_text: str | None = None) -> None:
    """Run ``mcquad argv`` in a fresh copy of the inputs and check the contract."""
    import contextlib
    import io
    import os as _os

    from mcquad.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        top = Path(tmp)
        cwd = top / "a" / "cwd"  # "../outside" stays inside the temporary tree
        shutil.copytree(inputs, cwd)
        if spec_text is not None:
            (cwd / "spec.toml").write_text(spec_text)
        out = _out_of(argv, cwd)
        before = _snapshot(top, out)
        err, std = io.StringIO(), io.StringIO()
        with contextlib.chdir(cwd), contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = main(list(argv))  # an exception here is the traceback a user would see
        assert rc in (0, 2), (rc, err.getvalue())
        if rc == 2:
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and lines[0].startswith("mcquad"), err.getvalue()
        else:
            assert "Traceback" not in err.getvalue()
        after = _snapshot(top, out)
        if out is not None and "--data-dir" in argv:  # a --data-dir is written to as well
            d = argv[argv.index("--data-dir") + 1] if argv.index("--data-dir") + 1 < len(argv) else ""
            dd = Path(_os.path.normpath(cwd / d)) if d else None
            if dd is not None:
                before, after = ({k: v for k, v in s.items()
                                  if not (top / k == dd or dd in (top / k).parents)} for s in (before, after))
        if out is not None:  # the directories leading to --out may be made, empty but for it
            after = {k: v for k, v in after.items()
                     if k in before or not (v is None and top / k in out.parents)}
        assert after == before, f"written outside --out: {sorted(set(after) ^ set(before))}"


@pytest.fixture(scope="module", autouse=True)
def _no_shared_data_dir():
    old = os.environ.pop("MCQUAD_DATA_DIR", None)
    yield
    if old is not None:
        os.environ["MCQUAD_DATA_DIR"] = old


CLI_FAST = settings(max_examples=40, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
CLI_SLOW = settings(max_examples=600, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _cli_test(settings_):
    @settings_
    @given(argv=any_argv)
    def check(cli_inputs, argv):
        run_cli(argv, cli_inputs)

    return check


def test_cli_fuzz_exit_0_or_one_line_exit_2(cli_inputs):
    _cli_test(CLI_FAST)(cli_inputs)


# -- spec files: a valid tiny spec with one to three of its keys replaced, dropped or added ---------------

def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{ " + ", ".join(f"{json.dumps(k)} = {_toml(x)}" for k, x in v.items()) + " }"


def _spec_text(data: dict) -> str:
    lines = [f"{json.dumps(k)} = {_toml(v)}" for k, v in data.items() if k not in ("env", "method")]
    for table in ("env", "method"):
        for entry in data.get(table, []):
            lines.append(f"[[{table}]]")
            lines += [f"{json.dumps(k)} = {_toml(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


junk = st.sampled_from([0, -1, 2.5, 5.9, "three", "", True, False, [], {}, [1, "a"], float("nan"),
                        float("inf"), "../evil", "a/../../b", {"refine": 0}, "refine=20", {"nope": 1}, None])
cheap = st.sampled_from([1, 2, 3, 0.5, "CartPole", "uniform", "adaptive", "global", [1, 2], [0.5, 4]])
top_keys = st.sampled_from(["name", "seed", "trials", "budget_multipliers", "gamma", "title", "trails",
                            "quick"])
env_keys = st.sampled_from(["id", "label", "policy", "n_starts", "budget_base", "env_kwargs", "seed0",
                            "horizon", "smoothing_degree", "reward_noise", "truth", "horizn"])
method_keys = st.sampled_from(["name", "values", "grid", "label", "rule", "accept", "tol", "pilot", "acept"])
edit = st.tuples(st.sampled_from(["top", "env", "method", "dup-env", "dup-method"]),
                 st.one_of(top_keys, env_keys, method_keys), st.one_of(junk, cheap, st.none()))


def _edited(edits) -> dict:
    import copy
    import tomllib

    data = copy.deepcopy(tomllib.loads(FUZZ_SPEC))
    for where, key, value in edits:
        if where.startswith("dup"):
            table = data["env" if where == "dup-env" else "method"]
            table.append({**table[0], **({key: value} if value is not None else {})})
            continue
        target = data if where == "top" else data[where][0]
        if value is None:
            target.pop(key, None)
        else:
            target[key] = value
    return data


def _spec_test(settings_):
    @settings_
    @given(edits=st.lists(edit, min_size=1, max_size=3), force=st.booleans())
    def check(cli_inputs, edits, force):
        try:
            text = _spec_text(_edited(edits))
        except (TypeError, KeyError):  # e.g. an [[env]] table replaced by a scalar: not writable as TOML
            return
        run_cli(["sweep", "spec.toml", "--out", "out", "--engine", "serial", "--quiet"] + ["--force"] * force,
                cli_inputs, spec_text=text)

    return check


# each example is a whole sweep: few of them, and a failure is reported as found, not shrunk
# (shrinking through sweeps would outlast the watchdog)
SPEC_FAST = settings(CLI_FAST, max_examples=25, phases=[Phase.explicit, Phase.generate])


def test_spec_fuzz_exit_0_or_one_line_exit_2(cli_inputs):
    _spec_test(SPEC_FAST)(cli_inputs)


@pytest.mark.slow
def test_long_fuzz_cli_and_specs(cli_inputs):
    _cli_test(CLI_SLOW)(cli_inputs)
    _spec_test(CLI_SLOW)(cli_inputs)
