"""The reports' figures place each method by its declared kind: uniform at h, adaptive at ĥ, dashed."""

import numpy as np
import pandas as pd

from mcquad.experiments import figures


def _summary():
    rows = [("E", "uniform", "h", 4.0, 1, 10, 0.5, 4.0), ("E", "uniform", "h", 16.0, 1, 10, 0.8, 16.0),
            ("E", "step-free", "tol", 0.1, 1, 10, 0.2, 30.0),
            ("E", "step-free", "tol", 1.0, 1, 10, 0.3, 90.0)]
    s = pd.DataFrame(rows, columns=["env", "method", "param_name", "param", "budget_multiplier", "budget",
                                    "mean_abs_error", "h_hat"])
    return s.assign(ci_low=s["mean_abs_error"] / 2, ci_high=s["mean_abs_error"] * 2, n_infeasible=0,
                    mean_log10_error=np.log10(s["mean_abs_error"]), log10_ci_low=-1.0, log10_ci_high=0.0)


def test_error_vs_h_places_adaptive_methods_at_h_hat():
    ax = figures.error_vs_h(_summary(), "E", adaptive=["step-free"])
    lines = {line.get_label(): line for line in ax.get_lines()}
    uniform = lines["uniform, B=10"]
    assert list(uniform.get_xdata()) == [4, 16] and uniform.get_linestyle() == "-"
    assert list(lines["step-free, B=10"].get_xdata()) == [30, 90]  # ĥ, not the tolerance
    assert lines["step-free, B=10"].get_linestyle() == "--"


def test_figure1_draws_the_first_adaptive_method_against_its_tolerance():
    fig = figures.figure1(_summary(), ["E"], adaptive=["step-free"])
    top, bottom = fig.axes
    assert bottom.get_title() == "E: step-free" and list(bottom.get_lines()[0].get_xdata()) == [0.1, 1.0]
    assert not figures.figure1(_summary(), ["E"], adaptive=[]).axes[1].get_visible()
