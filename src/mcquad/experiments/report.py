"""Results tables: per-cell summaries with bootstrap intervals, and the Markdown report.

A *cell* is one (env, method, param, budget); its trials give the errors.
Infeasible trials (no trajectory affordable) are counted, not averaged.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..estimator import cell_seed

CELL = ["env", "method", "param_name", "param", "budget_multiplier", "budget"]
# log10 of an error of exactly 0 is -inf; errors are floored at this fraction of |v| (or 1e-12).
LOG_FLOOR = 1e-12


def _bootstrap_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int, level: float = 0.95):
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
        lo, hi = _bootstrap_ci(err, rng, n_boot)
        llo, lhi = _bootstrap_ci(lerr, rng, n_boot)
        rows.append((*keys, len(g), int((~g["feasible"]).sum()),
                     float(err.mean()) if len(err) else np.nan, lo, hi,
                     float(lerr.mean()) if len(err) else np.nan, llo, lhi,
                     float(g["h_hat"].iloc[0]), float(g["mean_points"].iloc[0]),
                     float(ok["n_trajectories"].mean()) if len(ok) else 0.0, float(g["true_value"].iloc[0])))
    return pd.DataFrame(rows, columns=CELL + ["n_trials", "n_infeasible", "mean_abs_error", "ci_low", "ci_high",
                                              "mean_log10_error", "log10_ci_low", "log10_ci_high", "h_hat",
                                              "mean_points", "mean_trajectories", "true_value"])


def fmt(x: float) -> str:
    """A compact number for tables."""
    if x is None or not np.isfinite(x):
        return "–"
    if x == 0:
        return "0"
    a = abs(x)
    return f"{x:.3g}" if 1e-3 <= a < 1e5 else f"{x:.2e}"


def _param(p: float) -> str:
    return str(int(p)) if float(p).is_integer() else f"{p:g}"


def cell_table(summary: pd.DataFrame, env: str) -> str:
    """Markdown table for one env: rows (method, param), columns budgets, 'mean [lo, hi]'."""
    s = summary[summary["env"] == env]
    budgets = sorted(s["budget"].unique())
    head = "| method | param | points/traj | " + " | ".join(f"B = {b:,}" for b in budgets) + " |"
    lines = [head, "|" + "---|" * (3 + len(budgets))]
    for (method, pname, p), g in s.groupby(["method", "param_name", "param"], sort=False):
        cells = []
        by_b = g.set_index("budget")
        for b in budgets:
            if b not in by_b.index:
                cells.append("")
                continue
            r = by_b.loc[b]
            if r["n_infeasible"] == r["n_trials"]:
                cells.append("infeasible")
                continue
            c = f"{fmt(r['mean_abs_error'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}]"
            if r["n_infeasible"]:
                c += f" ({int(r['n_infeasible'])} infeasible)"
            cells.append(c)
        lines.append(f"| {method} | {pname}={_param(p)} | {fmt(g['mean_points'].iloc[0])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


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


def winners_table(summary: pd.DataFrame, env: str) -> str:
    w = winners(summary)
    w = w[w["env"] == env]
    methods = list(dict.fromkeys(w["method"]))
    lines = ["| budget | " + " | ".join(f"best {m}" for m in methods) + " | winner |",
             "|" + "---|" * (2 + len(methods))]
    for b, g in w.groupby("budget", sort=True):
        by_m = g.set_index("method")
        cells = [f"{fmt(by_m.loc[m, 'mean_abs_error'])} ({by_m.loc[m, 'param_name']}={_param(by_m.loc[m, 'param'])})"
                 if m in by_m.index else "–" for m in methods]
        win = g[g["winner"]]["method"].iloc[0]
        lines.append(f"| {b:,} | " + " | ".join(cells) + f" | **{win}** |")
    return "\n".join(lines)


def large_h(summary: pd.DataFrame, env: str, h_min: float = 500.0) -> pd.DataFrame:
    """Per budget: mean log10 error of uniform over its cells with h in [h_min, h_max]
    and of adaptive over its cells with ĥ(ε) in the same range, h_max being the
    largest h of the uniform grid (fully feasible cells only): the paper's
    "adaptive beats uniform at large h" question in one number each, over the
    range where both curves exist.

    Columns: ``budget``, ``uniform``, ``adaptive`` (NaN where no cell qualifies),
    ``n_uniform``, ``n_adaptive`` (cells averaged), ``adaptive_lower`` and ``h_max``.
    """
    s = summary[(summary["env"] == env) & (summary["n_infeasible"] == 0)]
    uni = s["method"].str.startswith("uniform")
    h_max = float(s.loc[uni, "param"].max()) if uni.any() else np.nan
    x = s["param"].where(s["param_name"] == "h", s["h_hat"])
    big = s[(x >= h_min) & (x <= h_max)]
    rows = []
    for b in sorted(s["budget"].unique()):
        g = big[big["budget"] == b]
        u = g[g["method"].str.startswith("uniform")]["mean_log10_error"]
        a = g[g["method"].str.startswith("adaptive")]["mean_log10_error"]
        um, am = (float(v.mean()) if len(v) else np.nan for v in (u, a))
        rows.append((int(b), um, am, len(u), len(a), bool(am < um), h_max))
    return pd.DataFrame(rows, columns=["budget", "uniform", "adaptive", "n_uniform", "n_adaptive",
                                       "adaptive_lower", "h_max"])


def large_h_table(summary: pd.DataFrame, env: str, h_min: float = 500.0) -> str:
    t = large_h(summary, env, h_min)
    span = f"{h_min:g} ≤ · ≤ {t['h_max'].iloc[0]:g}" if len(t) else f"≥ {h_min:g}"
    lines = [f"| budget | uniform, h: {span} | adaptive, ĥ(ε): {span} | adaptive lower |", "|---|---|---|---|"]
    for r in t.itertuples():
        lines.append(f"| {r.budget:,} | {r.uniform:.3f} ({r.n_uniform} cells) | {r.adaptive:.3f} "
                     f"({r.n_adaptive} cells) | {'yes' if r.adaptive_lower else 'no'} |")
    n = int(t["adaptive_lower"].sum())
    lines += ["", f"Adaptive's mean log10 error is lower at {n} of {len(t)} budgets."]
    return "\n".join(lines)


def paper_claim_figure1(summary: pd.DataFrame, env: str) -> tuple[bool, str]:
    """At the smallest budget: does every adaptive setting with tol > 0 beat every uniform h > 1?"""
    s = summary[(summary["env"] == env) & (summary["budget_multiplier"] == summary["budget_multiplier"].min())]
    ad = s[s["method"].str.startswith("adaptive") & (s["param"] > 0)]
    un = s[s["method"].eq("uniform") & (s["param"] > 1)]
    un_err = un["mean_abs_error"].where(un["n_infeasible"] == 0, np.inf)
    worst_ad, best_un = float(ad["mean_abs_error"].max()), float(un_err.min())
    ok = bool(worst_ad < best_un)
    return ok, (f"worst adaptive (tol > 0) mean abs error {fmt(worst_ad)} vs best uniform (h > 1) "
                f"{fmt(best_un)}: {'holds' if ok else 'does not hold'}")


# -- the compare sweep (issue 5) -------------------------------------------------------------------

PAPER_METHODS = ("uniform", "adaptive", "adaptive-coarse")  # trapezoid, as in the paper; the rest are new
SELF_TUNED = ("auto",)  # no oracle: never a candidate for the oracle-best


def compare_rows(summary: pd.DataFrame) -> pd.DataFrame:
    """Per (env, budget, method): the error at the oracle-best parameter and its ratios.

    Columns: the :func:`winners` columns plus ``mean_points``, ``ratio_uniform`` (error /
    best uniform's), ``ratio_adaptive`` (error / best paper adaptive trapezoid's) and
    ``ratio_oracle`` (error / the best of all methods but the self-tuned ones).
    """
    w = winners(summary)
    pts = summary.set_index(["env", "budget", "method", "param"])["mean_points"]
    w["mean_points"] = [pts.get((r.env, r.budget, r.method, r.param), np.nan) for r in w.itertuples()]
    out = []
    for (env, b), g in w.groupby(["env", "budget"], sort=True):
        err = g.set_index("method")["mean_abs_error"]
        uni = err.get("uniform", np.nan)
        ada = min((err[m] for m in ("adaptive", "adaptive-coarse") if m in err), default=np.nan)
        oracle = err.drop([m for m in SELF_TUNED if m in err]).min()
        g = g.assign(ratio_uniform=g["mean_abs_error"] / uni, ratio_adaptive=g["mean_abs_error"] / ada,
                     ratio_oracle=g["mean_abs_error"] / oracle)
        out.append(g)
    return pd.concat(out, ignore_index=True) if out else w


def compare_table(rows: pd.DataFrame, env: str) -> str:
    """Markdown: methods x budgets, 'error [95% CI] ×ratio-to-best-uniform (param, points/traj)'."""
    r = rows[rows["env"] == env]
    budgets = sorted(r["budget"].unique())
    lines = ["| method | " + " | ".join(f"B = {b:,}" for b in budgets) + " |", "|" + "---|" * (1 + len(budgets))]
    for m in dict.fromkeys(r["method"]):
        by_b = r[r["method"] == m].set_index("budget")
        cells = []
        for b in budgets:
            if b not in by_b.index:
                cells.append("infeasible")
                continue
            x = by_b.loc[b]
            cells.append(f"{fmt(x['mean_abs_error'])} [{fmt(x['ci_low'])}, {fmt(x['ci_high'])}] "
                         f"×{x['ratio_uniform']:.2f} ({x['param_name']}={_param(x['param'])}, "
                         f"{fmt(x['mean_points'])} pts)")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def auto_choices(df: pd.DataFrame, env: str) -> str:
    """Markdown: per budget, what ``auto`` chose over its trials (most frequent first)."""
    a = df[(df["env"] == env) & (df["method"] == "auto")]
    lines = ["| budget | auto's choices (trials) |", "|---|---|"]
    for b, g in a.groupby("budget", sort=True):
        counts = g["choice"].value_counts()
        lines.append(f"| {b:,} | " + ", ".join(f"{c} ({n})" for c, n in counts.items()) + " |")
    return "\n".join(lines)


def compare_targets(rows: pd.DataFrame, env: str, *, smooth: bool) -> list[str]:
    """The issue's targets for one env, measured: one Markdown bullet per target."""
    r = rows[rows["env"] == env]
    out = []
    if smooth:
        new = r[~r["method"].isin(PAPER_METHODS)]
        best = new.loc[new.groupby("budget")["mean_abs_error"].idxmin()]
        worst = best["ratio_adaptive"].max()
        cells = ", ".join(f"B={b:,}: {m} ×{x:.2f}" for b, m, x in zip(best["budget"], best["method"],
                                                                      best["ratio_adaptive"]))
        out.append(f"- Best new method ≤ 0.5× the best adaptive trapezoid at every budget: "
                   f"{'**met**' if worst <= 0.5 else f'**missed** (worst ×{worst:.2f}, {worst / 0.5:.2f}× the target)'}"
                   f" — {cells}.")
    a = r[r["method"] == "auto"].set_index("budget")["ratio_oracle"]
    all_b = sorted(r["budget"].unique())
    worst = a.reindex(all_b).max() if len(a) else np.nan
    cells = ", ".join(f"B={b:,}: ×{a[b]:.2f}" if b in a.index else f"B={b:,}: infeasible" for b in all_b)
    met = len(a) == len(all_b) and worst <= 1.5
    out.append(f"- auto within 1.5× of the oracle-best at every budget: "
               f"{'**met**' if met else f'**missed** (worst ×{worst:.2f}, {worst / 1.5:.2f}× the target)'} — {cells}.")
    return out
