"""Hypothesis fuzzing of the quadrature functions and of TrajectorySet.load.

Quadrature: on any input only InvalidArgument is raised; on valid input
(finite rewards whose integral is representable, h integer >= 1, tol >= 0,
dt > 0 finite, gamma in (0, 1]) the value is finite and the pivots are a
sorted subset of the indices holding 0 and L-1.  Loading a randomly damaged
directory either gives a whole set or raises DataError.

A small example budget runs in the normal suite; ``-m slow`` runs a long one.
Nothing may hang: a watchdog ends the process (with tracebacks) if one test
takes far longer than it should, since compiled loops cannot be interrupted.
"""

from __future__ import annotations

import faulthandler
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from mcquad import quadrature as q  # noqa: E402
from mcquad.errors import DataError, InvalidArgument  # noqa: E402
from mcquad.trajectories import TrajectorySet  # noqa: E402

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                database=None)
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
    elif kind == "metajson":
        (root / "meta.json").write_text(json.dumps(args[0]))
    elif kind == "array":
        import hashlib

        np.save(root / args[0], args[1], allow_pickle=False)
        meta = json.loads((root / "meta.json").read_text())
        meta["sha256"][args[0][:-4]] = hashlib.sha256((root / args[0]).read_bytes()).hexdigest()
        (root / "meta.json").write_text(json.dumps(meta))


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
    _damage_test(SLOW)(pristine)
