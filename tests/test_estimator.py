"""Budgeted Monte-Carlo estimator (Eq. 8) against a slow reference and hand-checked cases."""

import numpy as np
import pytest

from mcquad.errors import InvalidArgument
from mcquad.estimator import budgeted_trials, cell_seed, estimate, trial_generators


def reference_trial(values, costs, budget, gen):
    """One trial, one draw at a time: keep drawing while the running cost stays within budget."""
    # Same stream as the fast path: numpy's bounded integers are drawn sequentially,
    # so one big draw has the fast path's blocks as prefixes.
    draws = gen.integers(0, len(values), size=budget // int(np.min(costs)) + 1)
    total, kept = 0, []
    for d in draws:
        if total + costs[d] > budget:
            break
        total += costs[d]
        kept.append(d)
    if not kept:
        return np.nan, 0, 0
    return float(np.mean(values[kept])), len(kept), total


@pytest.mark.parametrize("budget", [1, 5, 17, 1000, 12345])
def test_matches_reference(budget):
    rng = np.random.default_rng(0)
    values = rng.normal(size=50)
    costs = rng.integers(1, 40, size=50)
    fast = budgeted_trials(values, costs, budget, trial_generators(20, "k", budget))
    for t, g in enumerate(trial_generators(20, "k", budget)):
        est, m, pts = reference_trial(values, costs, budget, g)
        assert fast.n_trajectories[t] == m
        assert fast.points_used[t] == pts
        np.testing.assert_equal(fast.estimate[t], est)
        assert pts <= budget


def test_hand_case():
    # Every trajectory costs 3: a budget of 10 affords exactly 3 of them.
    tr = estimate(np.array([1.0, 2.0, 3.0]), np.array([3, 3, 3]), 10, 50, seed=1)
    assert np.all(tr.n_trajectories == 3) and np.all(tr.points_used == 9)
    assert set(np.round(tr.estimate * 3).astype(int)) <= set(range(3, 10))


def test_infeasible_is_nan_with_m_zero():
    tr = estimate(np.array([1.0, 2.0]), np.array([11, 12]), 10, 7)
    assert np.all(np.isnan(tr.estimate)) and np.all(tr.n_trajectories == 0)
    assert not tr.feasible.any()


def test_partly_infeasible():
    # Start 0 costs more than the budget: trials that draw it first are infeasible, others stop at it.
    tr = estimate(np.array([5.0, 1.0]), np.array([100, 1]), 10, 200)
    assert 0 < (~tr.feasible).sum() < 200
    np.testing.assert_array_equal(tr.estimate[tr.feasible], 1.0)


def test_seeding_is_per_cell_and_order_free():
    a = trial_generators(5, 0, "CartPole", "adaptive", 0.5, 1000)
    b = trial_generators(10, 0, "CartPole", "adaptive", 0.5, 1000)
    assert a[3].integers(1 << 30) == b[3].integers(1 << 30)
    assert cell_seed(0, "x", 1.0).entropy == cell_seed(0, "x", 1.0).entropy
    assert cell_seed(0, "x", 1.0).entropy != cell_seed(0, "x", 2.0).entropy


def test_unbiased_on_average():
    rng = np.random.default_rng(3)
    values = rng.normal(10, 2, size=200)
    tr = estimate(values, np.full(200, 10), 500, 400, seed=2)
    se = values.std() / np.sqrt(50) / np.sqrt(400)
    assert abs(tr.estimate.mean() - values.mean()) < 5 * se


@pytest.mark.parametrize("budget, match", [(0, "budget"), (-5, "budget"), (1.5, "budget"), (True, "budget")])
def test_bad_budget(budget, match):
    with pytest.raises(InvalidArgument, match=match):
        estimate(np.ones(3), np.ones(3, int), budget, 2)


@pytest.mark.parametrize("values, costs, match", [
    (np.ones(3), np.zeros(3, int), "costs"),
    (np.array([1.0, np.nan]), np.ones(2, int), "values must be finite"),
    (np.ones(3), np.ones(2, int), "same"),
])
def test_bad_tables(values, costs, match):
    with pytest.raises(InvalidArgument, match=match):
        estimate(values, costs, 10, 2)


@pytest.mark.parametrize("costs,match", [
    ([1.5, 2.0], "costs must be integers"),  # not 1 point
    ([1.0, np.nan], "costs must be integers"),
    ([True, False], "costs must be integers"),
    (["a", "b"], "costs must be integers"),
])
def test_costs_are_never_truncated(costs, match):
    with pytest.raises(InvalidArgument, match=match):
        estimate([1.0, 2.0], costs, 10)


def test_integral_float_costs_are_accepted():
    a = estimate([1.0, 2.0], [1.0, 2.0], 10, 3, seed=4)
    b = estimate([1.0, 2.0], [1, 2], 10, 3, seed=4)
    assert np.array_equal(a.estimate, b.estimate) and np.array_equal(a.points_used, b.points_used)


@pytest.mark.parametrize("n", [2.5, "3", None, True, 0])
def test_non_integer_n_trials_is_an_invalid_argument(n):
    with pytest.raises(InvalidArgument, match="n_trials must be a positive integer"):
        estimate([1.0, 2.0], [1, 2], 10, n)


def test_an_overflowing_mean_is_an_error_not_inf():
    with pytest.raises(InvalidArgument, match="overflows float64"):
        estimate([1e308, 1.5e308], [1, 1], 10)


def test_trial_generators_are_made_on_demand_and_equal_the_listed_ones():
    """Ten million trials hold no ten million generators (about 1 kB each); each is the one its keys give."""
    gens = trial_generators(10**7, 3, "env", "uniform", 2.0, 500)
    assert len(gens) == 10**7
    for t in (0, 17, 10**7 - 1):
        want = np.random.default_rng(cell_seed(3, "env", "uniform", 2.0, 500, t)).integers(0, 2**62, 4)
        assert np.array_equal(gens[t].integers(0, 2**62, 4), want)
    assert np.array_equal(gens[-1].integers(0, 9, 3), gens[10**7 - 1].integers(0, 9, 3))
    small = trial_generators(3, 1)
    listed = [g.integers(0, 9, 5) for g in small]
    assert all(np.array_equal(a, b.integers(0, 9, 5)) for a, b in zip(listed, small[:]))
    r_lazy = estimate(np.arange(4.0), np.array([2, 3, 4, 5]), 20, 6, seed=1)
    r_list = budgeted_trials(np.arange(4.0), np.array([2, 3, 4, 5]), 20, list(trial_generators(6, 1)))
    assert np.array_equal(r_lazy.estimate, r_list.estimate, equal_nan=True)
    with pytest.raises(InvalidArgument, match="at most 10,000,000"):
        trial_generators(10**7 + 1)


def test_trials_beyond_memory_are_refused_before_drawing(monkeypatch):
    from mcquad import memory

    monkeypatch.setattr(memory, "available_memory", lambda: 10**8)  # 100 MB to spare
    values, costs = np.ones(4), np.full(4, 2)
    with pytest.raises(InvalidArgument, match=r"10,000,000 trials .* of memory; 95 MB is available"):
        budgeted_trials(values, costs, 10, trial_generators(10**7))  # 2.4 GB of results
    with pytest.raises(InvalidArgument, match=r"trajectories drawn per trial\) needs about"):
        budgeted_trials(values, costs, 10**9, trial_generators(2))  # 40 GB of draws per trial
    assert budgeted_trials(values, costs, 10, trial_generators(2)).feasible.all()
