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


@pytest.mark.parametrize("call", [lambda r: q.neighbour(r, max_points=5),
                                  lambda r: q.neighbour_many([r], max_points=5)])
def test_neighbour_has_the_overflow_guard_of_the_other_samplers(call):
    with pytest.raises(InvalidArgument, match="overflows float64"):
        call(np.full(10, 1e308))
