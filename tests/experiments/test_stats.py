"""The reports' statistics on small hand-made summaries whose answers are known."""

import numpy as np
import pandas as pd
import pytest

from mcquad.experiments import stats

COLS = ["env", "method", "param_name", "param", "budget_multiplier", "budget", "mean_abs_error", "ci_low",
        "ci_high", "n_trials", "n_infeasible", "mean_points", "h_hat"]


def _summary(rows):
    """rows: (method, param, budget, mean abs error, infeasible trials of 10)."""
    return pd.DataFrame([("E", m, "h" if m == "uniform" else "tol", p, b // 10, b, e, e, e, 10, k, 3.0,
                          np.nan) for m, p, b, e, k in rows], columns=COLS)


CLAIM = [  # at the smallest budget (10); tol = 0 and h = 1 are not part of the claim
    ("uniform", 1, 10, 0.01, 0), ("uniform", 4, 10, 1.0, 0), ("adaptive", 0, 10, 9.0, 0),
    ("adaptive", 0.5, 10, 0.8, 0), ("uniform", 4, 20, 0.001, 0),
]


@pytest.mark.parametrize("extra, holds, worst, best", [
    ([], True, 0.8, 1.0),
    # an infeasible uniform cell is beaten by any feasible adaptive one, however small its feasible mean
    ([("uniform", 16, 10, 0.1, 1)], True, 0.8, 1.0),
    # an infeasible adaptive cell beats nothing, however small its feasible mean
    ([("adaptive", 2.0, 10, 0.1, 1)], False, np.inf, 1.0),
    ([("adaptive", 2.0, 10, 1.5, 0)], False, 1.5, 1.0),
    ([("adaptive", 2.0, 10, np.nan, 10), ("uniform", 16, 10, np.nan, 10)], False, np.inf, 1.0),
])
def test_figure1_claim_treats_infeasible_cells_alike_on_both_sides(extra, holds, worst, best):
    s = _summary(CLAIM + extra)
    got = stats.figure1_claim(s, "E", uniform=["uniform"], adaptive=["adaptive"])
    assert got == (holds, worst, best)


def test_figure1_claim_without_cells_is_not_applicable():
    s = _summary([("uniform", 4, 10, 1.0, 0)])
    assert stats.figure1_claim(s, "E", uniform=["uniform"], adaptive=["adaptive"])[0] is None


def test_compare_rows_ratios():
    s = _summary([
        ("uniform", 1, 10, 4.0, 0), ("uniform", 2, 10, 2.0, 0), ("uniform", 8, 10, 0.1, 3),  # infeasible: out
        ("adaptive", 1.0, 10, 1.0, 0), ("adaptive", 2.0, 10, 1.2, 0), ("global", 5, 10, 0.5, 0),
        ("auto", 0.2, 10, 0.3, 0),
    ])
    rows = stats.compare_rows(s, uniform=["uniform"], adaptive=["adaptive"], tuned=["auto"])
    rows = rows.set_index("method")
    assert rows.loc["uniform", "param"] == 2 and rows.loc["adaptive", "param"] == 1.0
    assert rows["ratio_uniform"].to_dict() == {"adaptive": 0.5, "auto": 0.15, "global": 0.25, "uniform": 1.0}
    assert rows.loc["global", "ratio_adaptive"] == 0.5
    # the oracle-best leaves out the self-tuned method, so auto can be below 1
    assert rows.loc["auto", "ratio_oracle"] == pytest.approx(0.6)
    assert rows.loc["global", "ratio_oracle"] == 1.0


def test_bootstrap_interval_brackets_the_mean():
    x = np.random.default_rng(0).normal(size=200)
    lo, hi = stats.bootstrap_ci(x, np.random.default_rng(1), 2000)
    se = x.std(ddof=1) / np.sqrt(len(x))
    assert lo < x.mean() < hi and hi - lo == pytest.approx(2 * 1.96 * se, rel=0.15)
