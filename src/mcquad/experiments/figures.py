"""The sweep reports' figures, built from the per-cell summaries of :func:`.stats.summarise`.

Error curves against the (average) step h: methods that observe uniformly are drawn solid
against h, adaptive ones dashed at their mean step ĥ (Eq. 16); one colour per budget.  Cells
with any infeasible trial are left out (the report counts them).  Which method is which is
given by the caller (``adaptive``: labels of adaptive methods), from the methods' declared
properties.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

import pandas as pd

from .. import plotting

_STATS = {"abs": ("mean_abs_error", "ci_low", "ci_high", "log", "mean |V̂ − v|"),
          "log10": ("mean_log10_error", "log10_ci_low", "log10_ci_high", "linear", "mean log10 |V̂ − v|")}


def _stat(stat: str):
    try:
        return _STATS[stat]
    except KeyError:
        raise ValueError(f"unknown stat {stat!r}; use 'abs' or 'log10'") from None


def error_vs_h(summary: pd.DataFrame, env: str, ax=None, *, adaptive: Collection[str], stat: str = "abs",
               methods: Sequence[str] | None = None, legend: bool = True):
    """Error against the (average) step h for one env, one curve per (method, budget).

    adaptive : labels of the methods placed at ĥ(ε) (dashed); the others at their parameter h (solid).
    stat : ``"abs"`` plots the mean absolute error on a log axis; ``"log10"`` the
        mean of log10 |V̂ − v| on a linear axis (the paper's Figure 2).
    """
    col, lo, hi, yscale, ylabel = _stat(stat)
    s = summary[(summary["env"] == env) & (summary["n_infeasible"] == 0)]
    colours = plotting.budget_colours(summary.loc[summary["env"] == env, "budget"].unique())
    curves, bands, styles = {}, {}, {}
    for m in methods or list(dict.fromkeys(s["method"])):
        for b, g in s[s["method"] == m].groupby("budget"):
            name = f"{m}, B={b:,}"
            x = g["h_hat"] if m in adaptive else g["param"]
            curves[name], bands[name] = (x, g[col]), (g[lo], g[hi])
            styles[name] = dict(ls="--" if m in adaptive else "-", marker="." if m in adaptive else None,
                                color=colours[b], lw=1.4)
    return plotting.plot_curves(curves, intervals=bands, styles=styles, ax=ax, yscale=yscale, ylabel=ylabel,
                                xlabel="h (fine steps; adaptive at ĥ(ε))", title=env,
                                legend={"fontsize": 6, "ncol": 2} if legend else False)


def error_vs_tol(summary: pd.DataFrame, env: str, method: str, ax=None, *, legend: bool = True):
    """One method's error against its tolerance ε (symlog axis, so ε = 0 shows), one curve per budget."""
    s = summary[(summary["env"] == env) & (summary["method"] == method) & (summary["n_infeasible"] == 0)]
    colours = plotting.budget_colours(summary.loc[summary["env"] == env, "budget"].unique())
    curves, bands, styles = {}, {}, {}
    for b, g in s.groupby("budget"):
        name = f"B={b:,}"
        curves[name], bands[name] = (g["param"], g["mean_abs_error"]), (g["ci_low"], g["ci_high"])
        styles[name] = dict(ls="--", marker=".", color=colours[b])
    return plotting.plot_curves(curves, intervals=bands, styles=styles, ax=ax,
                                xscale=("symlog", {"linthresh": 0.1}), xlabel="tolerance ε",
                                ylabel="mean |V̂ − v|", title=f"{env}: {method}",
                                legend={"fontsize": 6} if legend else False)


def figure1(summary: pd.DataFrame, envs: Sequence[str], *, adaptive: Sequence[str]):
    """Paper Figure 1: per env, error vs h (top) and the first adaptive method's error vs ε (bottom)."""
    fig, axes = plotting.grid(2 * len(envs), rows=2, cols=len(envs), size=(5.2, 3.75))
    for j, env in enumerate(envs):
        error_vs_h(summary, env, axes[0, j], adaptive=adaptive, stat="abs")
        present = set(summary.loc[summary["env"] == env, "method"])
        first = next((m for m in adaptive if m in present), None)
        if first is not None:
            error_vs_tol(summary, env, first, axes[1, j])
        else:
            axes[1, j].set_visible(False)
    fig.tight_layout()
    return fig


def figure2(summary: pd.DataFrame, envs: Sequence[str], *, adaptive: Sequence[str]):
    """Paper Figure 2: one panel per env, mean log10 error vs h, adaptive dashed at ĥ(ε)."""
    fig, axes = plotting.grid(len(envs), size=(5.2, 4.0))
    for k, env in enumerate(envs):
        error_vs_h(summary, env, axes.flat[k], adaptive=adaptive, stat="log10", legend=(k == 0))
    fig.tight_layout()
    return fig


def compare_figure(rows: pd.DataFrame, envs: Sequence[str], *, paper: Collection[str],
                   tuned: Collection[str]):
    """Per env: each method's error at its oracle-best parameter against the budget (log-log).

    ``paper`` methods solid, ``tuned`` ones dash-dotted and thick, the others dashed; a method has
    the same colour in every panel.
    """
    import matplotlib.pyplot as plt

    methods = sorted(set(rows["method"]))
    styles = {m: dict(ls="-" if m in paper else "-." if m in tuned else "--", marker=".",
                      lw=2.2 if m in tuned else 1.2, color=plt.get_cmap("tab20")(i % 20))
              for i, m in enumerate(methods)}
    fig, axes = plotting.grid(len(envs), rows=1, size=(5.2, 4.2))
    for k, env in enumerate(envs):
        r = rows[rows["env"] == env]
        curves = {m: (g["budget"], g["mean_abs_error"]) for m in methods if len(g := r[r["method"] == m])}
        plotting.plot_curves(curves, styles=styles, ax=axes[0, k], xlabel="budget B (observations)",
                             ylabel="mean |V̂ − v| at the best parameter", title=env,
                             legend={"fontsize": 7, "ncol": 2} if k == 0 else False)
    fig.tight_layout()
    return fig


def coverage_figure(cov: pd.DataFrame, envs: Sequence[str]):
    """Per env: each cell's coverage against its points per trajectory, the default (total) interval
    filled and the Student-t one hollow, with the nominal 95% and the 90% target drawn."""
    fig, axes = plotting.grid(len(envs), size=(5.0, 3.8))
    for k, env in enumerate(envs):
        ax = axes.flat[k]
        c = cov[(cov["env"] == env) & (cov["n_feasible"] > 0)]
        cols = plotting.budget_colours(sorted(c["budget"].unique()))
        for b, g in c.groupby("budget"):
            x = g["mean_points"].where(g["mean_points"] > 0)
            ax.scatter(x, g["coverage"], s=14, color=cols[b], label=f"B = {b:,}")
            ax.scatter(x, g["coverage_mc"], s=14, facecolors="none", edgecolors=cols[b], lw=0.8)
        for y, ls in ((0.95, "-"), (0.9, ":")):
            ax.axhline(y, color="grey", ls=ls, lw=0.8)
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("points per trajectory")
        ax.set_ylabel("coverage (filled: total, hollow: Student t)")
        ax.set_title(env)
        if k == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
