"""Statistics over a sweep's results: per-cell summaries with bootstrap intervals, and the comparisons
the reports make.

A *cell* is one (env, method, param, budget); its trials give the errors.  Infeasible trials
(no trajectory affordable) are counted, not averaged.  Functions that compare groups of
methods take the groups as lists of method labels: which label plays which part is decided
by the caller from the methods' declared properties, never from their names.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..estimator import cell_seed

CELL = ["env", "method", "param_name", "param", "budget_multiplier", "budget"]
# log10 of an error of exactly 0 is -inf; errors are floored at this fraction of |v| (or 1e-12).
LOG_FLOOR = 1e-12


def bootstrap_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int,
                 level: float = 0.95) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of ``x`` (n,): ``(low, high)``; NaN for an empty ``x``."""
    if len(x) == 0:
        return np.nan, np.nan
    if len(x) == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    means = x[rng.integers(0, len(x), size=(n_boot, len(x)))].mean(axis=1)
    a = (1 - level) / 2
    lo, hi = np.quantile(means, [a, 1 - a])
    return float(lo), float(hi)


def summarise(df: pd.DataFrame, *, n_boot: int = 2000, seed: int = 0) -> pd.DataFrame:
    """One row per cell: mean absolute error and mean log10 error with 95% percentile-bootstrap intervals.

    Columns: the cell keys, ``n_trials``, ``n_infeasible``, ``mean_abs_error``, ``ci_low``,
    ``ci_high``, ``mean_log10_error``, ``log10_ci_low``, ``log10_ci_high``, ``h_hat``,
    ``mean_points``, ``mean_trajectories``, ``true_value``.
    """
    rows = []
    for keys, g in df.groupby(CELL, sort=True):
        ok = g[g["feasible"]]
        err = ok["abs_error"].to_numpy(float)
        floor = LOG_FLOOR * max(1.0, abs(float(g["true_value"].iloc[0])))
        lerr = np.log10(np.maximum(err, floor))
        rng = np.random.default_rng(cell_seed("bootstrap", seed, *keys))
        lo, hi = bootstrap_ci(err, rng, n_boot)
        llo, lhi = bootstrap_ci(lerr, rng, n_boot)
        rows.append((*keys, len(g), int((~g["feasible"]).sum()),
                     float(err.mean()) if len(err) else np.nan, lo, hi,
                     float(lerr.mean()) if len(err) else np.nan, llo, lhi,
                     float(g["h_hat"].iloc[0]), float(g["mean_points"].iloc[0]),
                     float(ok["n_trajectories"].mean()) if len(ok) else 0.0, float(g["true_value"].iloc[0])))
    return pd.DataFrame(rows, columns=CELL + ["n_trials", "n_infeasible", "mean_abs_error", "ci_low",
                                              "ci_high", "mean_log10_error", "log10_ci_low", "log10_ci_high",
                                              "h_hat", "mean_points", "mean_trajectories", "true_value"])


def winners(summary: pd.DataFrame) -> pd.DataFrame:
    """For each (env, budget): the best parameter of each method and the overall winner.

    Only cells where every trial was feasible compete.
    """
    ok = summary[summary["n_infeasible"] == 0]
    rows = []
    for (env, b), g in ok.groupby(["env", "budget"], sort=True):
        best = g.loc[g.groupby("method")["mean_abs_error"].idxmin()]
        w = best.loc[best["mean_abs_error"].idxmin()]
        for _, r in best.iterrows():
            rows.append((env, b, r["method"], r["param_name"], r["param"], r["mean_abs_error"],
                         r["ci_low"], r["ci_high"], r["method"] == w["method"]))
    return pd.DataFrame(rows, columns=["env", "budget", "method", "param_name", "param", "mean_abs_error",
                                       "ci_low", "ci_high", "winner"])


def large_h(summary: pd.DataFrame, env: str, *, uniform: Sequence[str], adaptive: Sequence[str],
            h_min: float = 500.0) -> pd.DataFrame:
    """Per budget: mean log10 error of the ``uniform`` methods over their cells with h in [h_min, h_max]
    and of the ``adaptive`` ones over their cells with ĥ(ε) in the same range, h_max being the
    largest h of the uniform grid (fully feasible cells only): the paper's
    "adaptive beats uniform at large h" question in one number each, over the
    range where both curves exist.

    Columns: ``budget``, ``uniform``, ``adaptive`` (NaN where no cell qualifies),
    ``n_uniform``, ``n_adaptive`` (cells averaged), ``adaptive_lower`` and ``h_max``.
    """
    s = summary[(summary["env"] == env) & (summary["n_infeasible"] == 0)]
    uni, ada = s["method"].isin(list(uniform)), s["method"].isin(list(adaptive))
    h_max = float(s.loc[uni, "param"].max()) if uni.any() else np.nan
    x = s["param"].where(uni, s["h_hat"])
    big = (x >= h_min) & (x <= h_max)
    rows = []
    for b in sorted(s["budget"].unique()):
        at = big & (s["budget"] == b)
        u, a = s.loc[at & uni, "mean_log10_error"], s.loc[at & ada, "mean_log10_error"]
        um, am = (float(v.mean()) if len(v) else np.nan for v in (u, a))
        rows.append((int(b), um, am, len(u), len(a), bool(am < um), h_max))
    return pd.DataFrame(rows, columns=["budget", "uniform", "adaptive", "n_uniform", "n_adaptive",
                                       "adaptive_lower", "h_max"])


def figure1_claim(summary: pd.DataFrame, env: str, *, uniform: Sequence[str], adaptive: Sequence[str]):
    """The paper's Figure-1 claim at the smallest budget: every ``adaptive`` setting with tol > 0 has a
    lower mean absolute error than every ``uniform`` one with h > 1.

    A cell with an infeasible trial gives no estimate in that trial, so on both sides it counts as an
    infinite error: it can be beaten, it beats nothing.  Returns ``(holds, worst adaptive error, best
    uniform error)``; ``holds`` is None when either side has no cell.
    """
    smallest = summary["budget_multiplier"] == summary["budget_multiplier"].min()
    s = summary[(summary["env"] == env) & smallest]
    err = s["mean_abs_error"].where(s["n_infeasible"] == 0, np.inf)
    ad = err[s["method"].isin(list(adaptive)) & (s["param"] > 0)]
    un = err[s["method"].isin(list(uniform)) & (s["param"] > 1)]
    if ad.empty or un.empty:
        return None, np.nan, np.nan
    worst_ad, best_un = float(ad.max()), float(un.min())
    return bool(worst_ad < best_un), worst_ad, best_un


def compare_rows(summary: pd.DataFrame, *, uniform: Sequence[str], adaptive: Sequence[str],
                 tuned: Sequence[str] = ()) -> pd.DataFrame:
    """Per (env, budget, method): the error at the oracle-best parameter and its ratios.

    Columns: the :func:`winners` columns plus ``mean_points``, ``ratio_uniform`` (error / the best
    of the ``uniform`` methods'), ``ratio_adaptive`` (error / the best of the ``adaptive`` ones') and
    ``ratio_oracle`` (error / the best of all methods but the ``tuned`` ones, which choose their own
    parameter and so have no oracle-best).
    """
    w = winners(summary)
    pts = summary.set_index(["env", "budget", "method", "param"])["mean_points"]
    w["mean_points"] = [pts.get((r.env, r.budget, r.method, r.param), np.nan) for r in w.itertuples()]
    out = []
    for _, g in w.groupby(["env", "budget"], sort=True):
        err = g.set_index("method")["mean_abs_error"]
        uni = min((err[m] for m in uniform if m in err), default=np.nan)
        ada = min((err[m] for m in adaptive if m in err), default=np.nan)
        oracle = err.drop([m for m in tuned if m in err]).min()
        out.append(g.assign(ratio_uniform=g["mean_abs_error"] / uni, ratio_adaptive=g["mean_abs_error"] / ada,
                            ratio_oracle=g["mean_abs_error"] / oracle))
    return pd.concat(out, ignore_index=True) if out else w


def coverage(df: pd.DataFrame, *, tuned: Sequence[str] = ()) -> pd.DataFrame:
    """Per cell: how often the intervals hold the true value, and how wide they are.

    Over the feasible trials of each cell: ``coverage`` (the default, total interval's ``covers``),
    ``coverage_mc`` (the Student-t interval's), ``half_width`` and ``mc_half_width`` (means),
    ``mean_points``, ``bias_within_3se`` (the fraction of trials whose probe's bias estimate lies within
    3 of its standard errors of ``level_bias``, the bias measured on the whole pool); and per
    (env, budget) the *oracle width*: the mean Monte-Carlo half-width of the
    oracle-best cell (smallest mean absolute error among the fully feasible cells of every method but
    the ``tuned`` ones), with ``width_ratio`` = half_width / oracle width.
    """
    keys = ["env", "method", "param", "budget_multiplier", "budget"]
    ok = df[df["feasible"]].copy()
    # the probe's bias estimate against the bias measured on the whole pool (NaN without a probe)
    miss = (ok["bias_estimate"] - ok["level_bias"]).abs()
    slack = 1e-9 * ok["true_value"].abs().clip(lower=1.0)
    ok["bias_within_3se"] = (miss <= 3 * ok["bias_se"] + slack).where(ok["bias_estimate"].notna())
    g = ok.groupby(keys, sort=True)
    out = g.agg(n_feasible=("feasible", "size"), coverage=("covers", "mean"),
                coverage_mc=("covers_mc", "mean"), half_width=("half_width", "mean"),
                mc_half_width=("mc_half_width", "mean"), mean_abs_error=("abs_error", "mean"),
                mean_points=("mean_points", "first"),
                bias_within_3se=("bias_within_3se", "mean")).reset_index()
    n_trials = df.groupby(keys, sort=True).size().rename("n_trials").reset_index()
    out = out.merge(n_trials, on=keys, how="right")
    out["n_feasible"] = out["n_feasible"].fillna(0).astype(int)
    full = out[(out["n_feasible"] == out["n_trials"]) & ~out["method"].isin(list(tuned))]
    oracle = full.loc[full.groupby(["env", "budget"])["mean_abs_error"].idxmin(),
                      ["env", "budget", "mc_half_width", "method", "param"]]
    oracle = oracle.rename(columns={"mc_half_width": "oracle_width", "method": "oracle_method",
                                    "param": "oracle_param"})
    out = out.merge(oracle, on=["env", "budget"], how="left")
    out["width_ratio"] = out["half_width"] / out["oracle_width"]
    return out


def coverage_by_method(cov: pd.DataFrame, *, level: float = 0.9) -> pd.DataFrame:
    """Per (env, method, budget): the worst coverage over the method's parameters (cells with a
    feasible trial), the number of its cells and of those below ``level``, and the worst Student-t
    coverage; the mean width ratio of the method's cells."""
    c = cov[cov["n_feasible"] > 0]
    return c.groupby(["env", "method", "budget"], sort=False).agg(
        worst=("coverage", "min"), worst_mc=("coverage_mc", "min"), cells=("coverage", "size"),
        below=("coverage", lambda x: int((x < level).sum())), width_ratio=("width_ratio", "min")).reset_index()
