"""What the samplers return: named tuples that unpack, for every public sampler."""

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.errors import InvalidArgument

R = np.sin(np.arange(300) / 17.0)
TS = [R, R[:50], np.ones(1)]

SINGLE = [
    lambda r: q.uniform(r, 4), lambda r: q.adaptive(r, 1e-3), lambda r: q.global_adaptive(r, max_points=9),
    lambda r: q.causal(r, 1e-3), lambda r: q.fixed(r, [3, 40]), lambda r: q.neighbour(r, max_points=9),
]
MANY = [
    lambda t: q.uniform_many(t, 4), lambda t: q.adaptive_many(t, 1e-3),
    lambda t: q.global_adaptive_many(t, max_points=9), lambda t: q.causal_many(t, 1e-3),
    lambda t: q.fixed_many(t, [3, 40]), lambda t: q.neighbour_many(t, max_points=9),
    lambda t: q.uniform_many_hs(t, [1, 4]), lambda t: q.adaptive_many_tols(t, [0.0, 1e-3]),
]


@pytest.mark.parametrize("call", SINGLE)
def test_a_single_call_is_a_named_tuple_that_unpacks(call):
    res = call(R)
    value, n_points, pivots = res
    assert isinstance(res, q.QuadResult) and isinstance(res, tuple)
    assert (value, n_points) == (res.value, res.n_points) and pivots is res.pivots
    assert n_points == len(pivots) and not pivots.flags.writeable


@pytest.mark.parametrize("call", MANY)
def test_a_batch_call_is_a_named_tuple_that_unpacks(call):
    res = call(TS)
    values, n_points = res
    assert isinstance(res, q.Batch) and values is res.values and n_points is res.n_points
    assert values.dtype == np.float64 and n_points.dtype == np.int64 and values.shape == n_points.shape
    assert values.shape[-1] == len(TS)


def _lazy(t):
    t = list(t)
    return q.CallbackSource([len(x) for x in t], lambda tr, idx: np.array([t[s][i] for s, i in zip(tr, idx)]))


@pytest.mark.parametrize("call", SINGLE + [q.full] + [lambda r, c=c: c([r]) for c in MANY + [q.full_many]]
                         + [lambda r, c=c: c(_lazy([r])) for c in MANY + [q.full_many]])
def test_every_sampler_has_the_overflow_guard(call):
    # finite rewards whose integral overflows float64: an error naming the cause, never inf
    with pytest.raises(InvalidArgument, match="overflows float64"):
        call(np.full(60, 1.7e308))
