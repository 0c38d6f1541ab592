"""Reward sources: every sampler against a lazy source evaluates exactly the points it charges and
returns the array path's values and point counts bitwise."""

from __future__ import annotations

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.errors import BudgetExhausted, InvalidArgument


def _trajectories(seed=0):
    rng = np.random.default_rng(seed)
    out = [np.array([0.7]), np.array([1.0, -2.0]), rng.normal(size=3), rng.normal(size=6)]
    t = np.arange(700)
    out.append(np.sin(t / 40.0) + 0.01 * rng.normal(size=700))  # smooth plus a little noise
    out.append(np.where(t < 333, 1.0, 3.0) + 0.3 * np.sin(t / 7.0))  # a jump
    out.append(np.cumsum(rng.normal(size=257)))  # a random walk
    out.append(rng.normal(size=1000).astype(np.float32))  # float32, noise
    return out


class Counting:
    """A reward function over known arrays that records every pair it is asked for."""

    def __init__(self, trajs):
        self.trajs = trajs
        self.pairs = []
        self.calls = 0

    def __call__(self, traj, idx):
        self.calls += 1
        self.pairs.extend(zip(traj.tolist(), idx.tolist()))
        return np.array([float(self.trajs[s][i]) for s, i in zip(traj, idx)])


def _lazy(trajs, **kw):
    fn = Counting(trajs)
    return q.CallbackSource(np.array([len(r) for r in trajs]), fn, **kw), fn


SAMPLERS = []
for rule in ("trapezoid", "simpson"):
    SAMPLERS.append((f"full-{rule}", lambda t, g, rule=rule: (q.full_many(t, gamma=g, dt=0.5), None)))
    for h in (1, 3, 50):
        SAMPLERS.append(
            (
                f"uniform-{rule}-{h}",
                lambda t, g, h=h, rule=rule: q.uniform_many(t, h, rule=rule, gamma=g, dt=0.5),
            )
        )
    for accept in q.get_rule(rule).accept_modes:
        for tol in (0.0, 1e-3, 0.1, 5.0):
            SAMPLERS.append(
                (
                    f"adaptive-{rule}-{accept}-{tol}",
                    lambda t, g, tol=tol, rule=rule, accept=accept: q.adaptive_many(
                        t, tol, rule=rule, gamma=g, accept=accept
                    ),
                )
            )
    for tol, mp in ((None, 3), (None, 40), (1e-2, None), (0.5, 30), (0.0, 10_000)):
        SAMPLERS.append(
            (
                f"global-{rule}-{tol}-{mp}",
                lambda t, g, tol=tol, mp=mp, rule=rule: q.global_adaptive_many(
                    t, tol=tol, max_points=mp, rule=rule, gamma=g
                ),
            )
        )
    for tol, ms in ((0.0, 1), (1e-3, 1), (0.1, 2), (10.0, 1)):
        SAMPLERS.append(
            (
                f"causal-{rule}-{tol}-{ms}",
                lambda t, g, tol=tol, ms=ms, rule=rule: q.causal_many(
                    t, tol, rule=rule, min_step=ms, gamma=g
                ),
            )
        )
    SAMPLERS.append(
        (
            f"fixed-{rule}",
            lambda t, g, rule=rule: q.fixed_many(t, [0, 2, 3, 10, 11, 300, 600], rule=rule, gamma=g),
        )
    )


@pytest.mark.parametrize("name,run", SAMPLERS, ids=[n for n, _ in SAMPLERS])
@pytest.mark.parametrize("gamma", [1.0, 0.999])
def test_lazy_source_charges_only_observed_points_and_equals_the_array_path(name, run, gamma):
    trajs = _trajectories()
    src, fn = _lazy(trajs)
    want_v, want_n = run(trajs, gamma)
    got_v, got_n = run(src, gamma)
    assert np.array_equal(got_v, want_v)  # bitwise, not close
    if want_n is None:  # full: every point
        want_n = got_n = np.array([len(r) for r in trajs])
    assert np.array_equal(got_n, want_n)
    assert len(fn.pairs) == len(set(fn.pairs)) == src.n_evaluations == int(np.sum(want_n))
    assert src.n_calls == fn.calls


def test_lazy_sweeps_equal_the_array_path_and_evaluate_each_point_once():
    trajs = _trajectories(1)
    for rule in ("trapezoid", "simpson"):
        src, fn = _lazy(trajs)
        tols = [0.5, 0.05, 1e-3]
        v, n = q.adaptive_many_tols(src, tols, rule=rule)
        wv, wn = q.adaptive_many_tols(trajs, tols, rule=rule)
        assert np.array_equal(v, wv) and np.array_equal(n, wn)
        assert len(fn.pairs) == len(set(fn.pairs)) == src.n_evaluations <= int(wn.sum())
        # Each point the finest tolerance charges was evaluated (the coarser ones observe subsets here).
        assert src.n_evaluations >= int(wn[-1].sum())
        src, fn = _lazy(trajs)
        v, n = q.uniform_many_hs(src, [4, 2, 64], rule=rule)
        wv, wn = q.uniform_many_hs(trajs, [4, 2, 64], rule=rule)
        assert np.array_equal(v, wv) and np.array_equal(n, wn)
        assert src.n_calls == 1 and src.n_evaluations == int(
            wn[1].sum()
        )  # h=2's pivots hold h=4's and h=64's


def test_lazy_requests_are_batched():
    trajs = _trajectories(2)
    src, _ = _lazy(trajs)
    q.uniform_many(src, 5)
    assert src.n_calls == 1  # all pivots of all trajectories at once
    src, _ = _lazy(trajs)
    _, n = q.adaptive_many(src, 1e-3)
    # One call per level of the bisection tree: at most ceil(log2(L)) + 1, far fewer than points.
    assert src.n_calls <= int(np.ceil(np.log2(max(len(r) for r in trajs)))) + 1 < int(n.sum())


def test_array_source_is_read_as_arrays():
    trajs = _trajectories(3)
    flat = np.concatenate([r.astype(np.float64) for r in trajs])
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in trajs])])
    for src in (q.ArraySource(trajs), q.ArraySource(flat, offsets)):
        assert np.array_equal(src.lengths, [len(r) for r in trajs])
        assert np.array_equal(src.values(np.array([4, 6]), np.array([10, 3])), [trajs[4][10], trajs[6][3]])
        a = q.adaptive_many(src, 1e-2)
        b = q.adaptive_many([r.astype(np.float64) for r in trajs], 1e-2)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_array_source_from_an_object_with_rewards_and_offsets():
    class Flat:
        rewards = np.array([1.0, 2.0, 3.0, 4.0])
        offsets = np.array([0, 1, 4])

    src = q.ArraySource(Flat())
    assert np.array_equal(src.lengths, [1, 3])
    assert src.values(np.array([1]), np.array([2]))[0] == 4.0


def test_callback_source_caches_and_enforces_its_budget_before_calling():
    trajs = _trajectories(4)
    src, fn = _lazy(trajs, max_evaluations=25)
    src.values(np.array([4, 4, 4]), np.array([1, 2, 1]))
    assert src.n_evaluations == 2 and src.n_calls == 1
    src.values(np.array([4]), np.array([2]))  # cached: no call
    assert src.n_calls == 1
    with pytest.raises(BudgetExhausted, match="at most 25"):
        q.uniform_many(src, 1)
    assert (
        src.n_evaluations == 2 and src.n_calls == 1 and len(fn.pairs) == 2
    )  # nothing evaluated past the cap
    v, n = q.uniform_many(q.CallbackSource([10], lambda t, i: np.ones(len(t)), max_evaluations=2), 100)
    assert n[0] == 2 and v[0] == 9.0


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: q.CallbackSource([3, 0], lambda t, i: t), "lengths must all be >= 1"),
        (lambda: q.CallbackSource([[3]], lambda t, i: t), "lengths must be a 1-D integer array"),
        (lambda: q.CallbackSource([3], "f"), "fn must be callable"),
        (lambda: q.CallbackSource([3], lambda t, i: t, max_evaluations=-1), "max_evaluations"),
        (lambda: q.full_many(q.CallbackSource([3], lambda t, i: np.ones(len(t) + 1))), "returned shape"),
        (lambda: q.full_many(q.CallbackSource([3], lambda t, i: np.full(len(t), np.nan))), "finite"),
        (
            lambda: q.CallbackSource([3], lambda t, i: t).values(np.array([0]), np.array([3])),
            "outside trajectory 0",
        ),
        (lambda: q.ArraySource(np.ones(4), np.array([0, 2, 2, 4])), "trajectory 1 is empty"),
    ],
)
def test_bad_sources_raise_invalid_argument(call, match):
    with pytest.raises(InvalidArgument, match=match):
        call()
