"""Markdown tables (and the sentences around them) for a sweep's report.

Inputs are the frames of :mod:`.stats` (``summarise``, ``winners``, ``compare_rows``, ``large_h``)
and, where groups of methods matter, lists of method labels chosen by the caller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from . import stats


def fmt(x: float) -> str:
    """A compact number for tables (``–`` for None, NaN and infinities)."""
    if x is None or not np.isfinite(x):
        return "–"
    if x == 0:
        return "0"
    a = abs(x)
    return f"{x:.3g}" if 1e-3 <= a < 1e5 else f"{x:.2e}"


def param_text(p: float) -> str:
    """A parameter value as written in a table: ``16``, ``0.125``."""
    return str(int(p)) if float(p).is_integer() else f"{p:g}"


def env_table(envs: Mapping[str, dict]) -> str:
    """The manifest's per-env facts: starts, true value, return and length ranges, truth."""
    lines = ["| env | starts | true value v | return range | return std | length range | truth |",
             "|---|---|---|---|---|---|---|"]
    for env, s in envs.items():
        lines.append(f"| {env} | {s['n_starts']} | {fmt(s['true_value'])} | "
                     f"{fmt(s['return_min'])} … {fmt(s['return_max'])} | {fmt(s['return_std'])} | "
                     f"{s['length_min']:,} … {s['length_max']:,} | {s['truth']} |")
    return "\n".join(lines)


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
        lines.append(f"| {method} | {pname}={param_text(p)} | {fmt(g['mean_points'].iloc[0])} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def winners_table(summary: pd.DataFrame, env: str) -> str:
    """Per budget: each method's best parameter and error, and the winner in bold."""
    w = stats.winners(summary)
    w = w[w["env"] == env]
    methods = list(dict.fromkeys(w["method"]))
    lines = ["| budget | " + " | ".join(f"best {m}" for m in methods) + " | winner |",
             "|" + "---|" * (2 + len(methods))]
    for b, g in w.groupby("budget", sort=True):
        by_m = g.set_index("method")
        cells = [f"{fmt(by_m.loc[m, 'mean_abs_error'])} ({by_m.loc[m, 'param_name']}="
                 f"{param_text(by_m.loc[m, 'param'])})" if m in by_m.index else "–" for m in methods]
        win = g[g["winner"]]["method"].iloc[0]
        lines.append(f"| {b:,} | " + " | ".join(cells) + f" | **{win}** |")
    return "\n".join(lines)


def h_hat_table(summary: pd.DataFrame, env: str, *, adaptive: Sequence[str], tolerances: Sequence[float],
                paper: Sequence[float] | None) -> str:
    """Our ĥ(ε) (of the ``adaptive`` methods' cells) next to the paper's, at the paper's ``tolerances``."""
    s = summary[(summary["env"] == env) & summary["method"].isin(list(adaptive))]
    ours = s.groupby("param")["h_hat"].first()
    lines = ["| ε | ĥ(ε) ours | ĥ(ε) paper |", "|---|---|---|"]
    for k, tol in enumerate(tolerances):
        o = ours.get(tol)
        lines.append(f"| {tol:g} | {fmt(o) if o is not None else '–'} | {paper[k] if paper else '–'} |")
    return "\n".join(lines)


def large_h_table(t: pd.DataFrame, h_min: float = 500.0) -> str:
    """The :func:`.stats.large_h` frame ``t`` as a table and a sentence."""
    span = f"{h_min:g} ≤ · ≤ {t['h_max'].iloc[0]:g}" if len(t) else f"≥ {h_min:g}"
    lines = [f"| budget | uniform, h: {span} | adaptive, ĥ(ε): {span} | adaptive lower |",
             "|---|---|---|---|"]
    for r in t.itertuples():
        lines.append(f"| {r.budget:,} | {r.uniform:.3f} ({r.n_uniform} cells) | {r.adaptive:.3f} "
                     f"({r.n_adaptive} cells) | {'yes' if r.adaptive_lower else 'no'} |")
    n = int(t["adaptive_lower"].sum())
    lines += ["", f"Adaptive's mean log10 error is lower at {n} of {len(t)} budgets."]
    return "\n".join(lines)


def figure1_claim_text(holds, worst_adaptive: float, best_uniform: float) -> str:
    """The :func:`.stats.figure1_claim` verdict in words."""
    if holds is None:
        return "not applicable (no adaptive setting with tol > 0 or no uniform h > 1)"
    return (f"worst adaptive (tol > 0) mean abs error {fmt(worst_adaptive)} vs best uniform (h > 1) "
            f"{fmt(best_uniform)}: {'holds' if holds else 'does not hold'}")


def compare_table(rows: pd.DataFrame, env: str) -> str:
    """Markdown: methods x budgets, 'error [95% CI] ×ratio-to-best-uniform (param, points/traj)'."""
    r = rows[rows["env"] == env]
    budgets = sorted(r["budget"].unique())
    lines = ["| method | " + " | ".join(f"B = {b:,}" for b in budgets) + " |",
             "|" + "---|" * (1 + len(budgets))]
    for m in dict.fromkeys(r["method"]):
        by_b = r[r["method"] == m].set_index("budget")
        cells = []
        for b in budgets:
            if b not in by_b.index:
                cells.append("infeasible")
                continue
            x = by_b.loc[b]
            cells.append(f"{fmt(x['mean_abs_error'])} [{fmt(x['ci_low'])}, {fmt(x['ci_high'])}] "
                         f"×{x['ratio_uniform']:.2f} ({x['param_name']}={param_text(x['param'])}, "
                         f"{fmt(x['mean_points'])} pts)")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def choices_table(df: pd.DataFrame, env: str, method: str) -> str:
    """Markdown: per budget, what the self-tuning ``method`` chose over its trials (most frequent first)."""
    a = df[(df["env"] == env) & (df["method"] == method)]
    lines = ["| budget | " + f"{method}'s choices (trials) |", "|---|---|"]
    for b, g in a.groupby("budget", sort=True):
        counts = g["choice"].value_counts()
        lines.append(f"| {b:,} | " + ", ".join(f"{c} ({n})" for c, n in counts.items()) + " |")
    return "\n".join(lines)


def _verdict(met: bool, worst: float, target: float) -> str:
    return "**met**" if met else f"**missed** (worst ×{worst:.2f}, {worst / target:.2f}× the target)"


def compare_targets(rows: pd.DataFrame, env: str, *, smooth: bool, paper: Sequence[str],
                    tuned: Sequence[str]) -> list[str]:
    """The compare sweep's targets for one env, measured: one Markdown bullet per target.

    On smooth rewards, the best method not among ``paper`` (the paper's and the peers') should be
    within 0.5× of the best paper adaptive trapezoid at every budget; every ``tuned`` method within
    1.5× of the oracle-best.
    """
    r = rows[rows["env"] == env]
    out = []
    if smooth:
        new = r[~r["method"].isin(list(paper))]
        best = new.loc[new.groupby("budget")["mean_abs_error"].idxmin()]
        worst = best["ratio_adaptive"].max()
        cells = ", ".join(f"B={b:,}: {m} ×{x:.2f}" for b, m, x in zip(best["budget"], best["method"],
                                                                      best["ratio_adaptive"]))
        out.append(f"- Best new method ≤ 0.5× the best adaptive trapezoid at every budget: "
                   f"{_verdict(worst <= 0.5, worst, 0.5)} — {cells}.")
    all_b = sorted(r["budget"].unique())
    for method in tuned:
        a = r[r["method"] == method].set_index("budget")["ratio_oracle"]
        worst = a.reindex(all_b).max() if len(a) else np.nan
        cells = ", ".join(f"B={b:,}: ×{a[b]:.2f}" if b in a.index else f"B={b:,}: infeasible" for b in all_b)
        met = len(a) == len(all_b) and worst <= 1.5
        out.append(f"- {method} within 1.5× of the oracle-best at every budget: "
                   f"{_verdict(met, worst, 1.5)} — {cells}.")
    return out


def _budget_rows(frame: pd.DataFrame, rows: Sequence[str], column: str, head: str, cell) -> str:
    """Markdown: one row per distinct ``rows`` of ``frame``, one column per value of ``column``
    (titled ``head.format(value)``); ``cell(row)`` writes a cell from the frame's one row for it
    (``infeasible`` where there is none)."""
    cols = sorted(frame[column].unique())
    lines = ["| " + " | ".join([*rows, *(head.format(c) for c in cols)]) + " |",
             "|" + "---|" * (len(rows) + len(cols))]
    for key, g in frame.groupby(list(rows), sort=False):
        by = g.set_index(column)
        cells = [cell(by.loc[c]) if c in by.index else "infeasible" for c in cols]
        lines.append("| " + " | ".join([*map(str, key), *cells]) + " |")
    return "\n".join(lines)


def coverage_table(by_method: pd.DataFrame, env: str) -> str:
    """Markdown: rows the methods, columns the budgets; each cell the worst coverage of the default
    interval over the method's parameters (a ``*`` marks cells below the level, the Student-t
    interval's worst in brackets)."""
    return _budget_rows(by_method[by_method["env"] == env], ["method"], "budget", "B = {:,}",
                        lambda r: f"{r['worst']:.0%}{'*' if r['below'] else ''} ({r['worst_mc']:.0%})")


def _worst(cov: pd.DataFrame, methods: Sequence[str], column: str) -> pd.DataFrame:
    """The smallest ``column`` per (env, method, budget multiplier) of ``methods``' cells."""
    s = cov[cov["method"].isin(list(methods))]
    return s.groupby(["env", "method", "budget_multiplier"], sort=False)[column].min().reset_index()


def width_table(cov: pd.DataFrame, methods: Sequence[str]) -> str:
    """Markdown: rows (env, method) of ``methods`` (the self-tuned ones), columns the budgets; each cell
    the default interval's mean half-width over the oracle width (the smallest over parameters)."""
    return _budget_rows(_worst(cov, methods, "width_ratio"), ["env", "method"], "budget_multiplier",
                        "B₀ × {:g}", lambda r: fmt(r["width_ratio"]))


def bias_table(cov: pd.DataFrame, methods: Sequence[str]) -> str:
    """Markdown: rows (env, method) of ``methods``, columns the budgets; each cell the fraction of the
    trials whose bias estimate is within 3 standard errors of the bias measured on the pool."""
    return _budget_rows(_worst(cov, methods, "bias_within_3se"), ["env", "method"], "budget_multiplier",
                        "B₀ × {:g}", lambda r: "–" if not np.isfinite(r["bias_within_3se"])
                        else f"{r['bias_within_3se']:.0%}")
