"""Argument checks live in quadrature/validate.py, agree everywhere, and refuse a bool as a number.

Every public sampler (and mcquad.evaluate, for the arguments it shares with them) goes through
:func:`mcquad.quadrature.validate.validate`; no other module of the layer checks an argument (the
rule registry says which names exist; a reward source's and a reward function's *outputs* are
checked where they are read)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import mcquad.quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.quadrature import validate as v

PKG = Path(q.__file__).parent
R = np.sin(np.arange(40) / 5.0)

# where a raise InvalidArgument may stand outside validate.py: (module, function)
OUTPUT_CHECKS = {("lazy.py", "fetch"), ("sources.py", "values"), ("rules.py", "register_rule"),
                 ("rules.py", "get_rule")}


def _raises_of_invalid_argument(path):
    tree = ast.parse(path.read_text())
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Raise) and "InvalidArgument" in ast.unparse(node.exc or node):
                    yield fn.name, node.lineno


def test_only_validate_checks_arguments():
    found = {(p.name, fn, line) for p in PKG.glob("*.py") if p.name != "validate.py"
             for fn, line in _raises_of_invalid_argument(p)}
    assert {(m, f) for m, f, _ in found} <= OUTPUT_CHECKS, sorted(found)


# Every numeric argument of every public sampler: (call with the argument replaced by x, its name).
NUMERIC = [
    (lambda x: q.full(R, dt=x), "dt"), (lambda x: q.full(R, gamma=x), "gamma"),
    (lambda x: q.full_many([R], gamma=x), "gamma"),
    (lambda x: q.uniform(R, x), "h"), (lambda x: q.uniform_many([R], x), "h"),
    (lambda x: q.uniform_many_hs([R], [2, x]), r"hs\[1\]"),
    (lambda x: q.adaptive(R, x), "tol"), (lambda x: q.adaptive_many([R], x), "tol"),
    (lambda x: q.adaptive_many_tols([R], [x]), r"tols\[0\]"),
    (lambda x: q.global_adaptive(R, max_points=x), "max_points"),
    (lambda x: q.global_adaptive(R, tol=x), "tol"),
    (lambda x: q.global_adaptive_many([R], max_points=x), "max_points"),
    (lambda x: q.neighbour(R, max_points=x), "max_points"), (lambda x: q.neighbour(R, tol=x), "tol"),
    (lambda x: q.neighbour_many([R], max_points=x, gamma=x), "gamma"),
    (lambda x: q.causal(R, x), "tol"), (lambda x: q.causal(R, 0.1, min_step=x), "min_step"),
    (lambda x: q.causal_many([R], 0.1, dt=x), "dt"),
    (lambda x: q.fixed(R, [3], gamma=x), "gamma"), (lambda x: q.fixed_many([R], [3], dt=x), "dt"),
    (lambda x: q.CallbackSource([3], lambda t, i: i, max_evaluations=x), "max_evaluations"),
]


@pytest.mark.parametrize("call,name", NUMERIC)
@pytest.mark.parametrize("x", [True, False, np.bool_(True)])
def test_a_bool_is_never_a_number(call, name, x):
    with pytest.raises(InvalidArgument, match=name) as e:
        call(x)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("call", [
    lambda p: q.full_many([R], parallel=p), lambda p: q.uniform_many([R], 2, parallel=p),
    lambda p: q.adaptive_many_tols([R], [0.1], parallel=p), lambda p: q.global_adaptive_many([R], max_points=5,
                                                                                             parallel=p),
    lambda p: q.causal_many([R], 0.1, parallel=p), lambda p: q.fixed_many([R], [2], parallel=p),
    lambda p: q.neighbour_many([R], max_points=5, parallel=p)])
def test_parallel_is_a_bool(call):
    with pytest.raises(InvalidArgument, match="parallel must be True or False, got 'yes'"):
        call("yes")
    assert np.array_equal(call(True)[0], call(False)[0])


@pytest.mark.parametrize("call", [
    lambda k: q.uniform(R, k).value, lambda k: q.uniform_many([R], k).values[0],
    lambda k: q.global_adaptive(R, max_points=k + 3).value, lambda k: q.neighbour(R, max_points=k + 3).value,
    lambda k: q.causal(R, 0.01, min_step=k).value])
def test_every_count_takes_an_integral_float_as_the_int(call):
    # one integer rule for h, max_points and min_step: 4.0 is 4, 4.5 is refused
    assert call(4.0) == call(4) == call(np.int32(4))
    with pytest.raises(InvalidArgument, match="must be an integer >= "):
        call(4.5)


@pytest.mark.parametrize("call,message", [
    (lambda: q.global_adaptive(R), "global_adaptive needs tol or max_points"),
    (lambda: q.global_adaptive_many([R]), "global_adaptive_many needs tol or max_points"),
    (lambda: q.neighbour(R), "neighbour needs tol or max_points"),
    (lambda: q.neighbour_many([R], tol=None), "neighbour_many needs tol or max_points"),
    (lambda: q.neighbour(R, max_points=5, rule="nope"), r"unknown rule 'nope' .* or 'cubic'"),
    (lambda: q.global_adaptive(R, max_points=2, rule="simpson"), "max_points must be an integer >= 3 for rule"),
    (lambda: q.neighbour(R, max_points=2, rule="simpson"), None),  # neighbour's pivots need only 2
])
def test_the_samplers_that_stop_on_either_say_so(call, message):
    if message is None:
        assert call().n_points == 2
    else:
        with pytest.raises(InvalidArgument, match=message):
            call()


def test_causal_refuses_a_rule_without_an_error_model():
    import dataclasses

    odd = dataclasses.replace(q.get_rule("trapezoid"), name="order-seven", order=7)
    with pytest.raises(InvalidArgument, match=r"rule 'order-seven' has order 7; causal needs an order in 1..4"):
        q.causal(R, 0.1, rule=odd)
    with pytest.raises(InvalidArgument, match="causal_many needs an order"):
        q.causal_many([R], 0.1, rule=odd)


def test_integer_and_is_number_are_the_one_rule():
    assert v.integer(4.0, "h", 1) == 4 and v.integer(2**70, "h", 1) == v.INT_CAP
    for bad in (True, 4.5, float("nan"), float("inf"), "4", None, 0):
        with pytest.raises(InvalidArgument, match=r"^h must be an integer >= 1, got "):
            v.integer(bad, "h", 1)
    assert [v.is_number(x) for x in (1, 1.5, np.float32(2), True, np.bool_(False), "1", None)] == \
        [True, True, True, False, False, False, False]


def test_h_hat_checks_in_validate():
    with pytest.raises(InvalidArgument, match="n_points must satisfy"):
        q.h_hat(np.array([5, 5]), np.array([1, 3]))
    L, n = v.lengths_and_counts(np.array([1, 5]), np.array([1, 3]))
    assert L.tolist() == [1, 5] and n.tolist() == [1, 3]


def test_evaluate_checks_its_shared_arguments_as_the_samplers_do():
    import mcquad

    def policy(obs):
        return np.zeros(1)

    for kw, name in [({"gamma": True}, "gamma"), ({"gamma": 1.5}, "gamma"), ({"budget": True}, "budget"),
                     ({"budget": 2.5}, "budget"), ({"budget": 0}, "budget")]:
        with pytest.raises(InvalidArgument, match=f"^{name} must be"):
            mcquad.evaluate("Pendulum-v1", policy, **{"budget": 100, **kw})
