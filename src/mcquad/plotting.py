"""Figures.  Every function takes ``ax=None`` (a new figure is made) and returns the Axes.

Inputs are the per-cell summaries of :func:`mcquad.experiments.report.summarise`.
Uniform methods are drawn solid against h; adaptive-type methods dashed,
placed on the h axis at their average step ĥ (Eq. 16).  One colour per budget.
Cells with any infeasible trial are left out (the report counts them).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

_STYLE = {"uniform": "-", "adaptive": "--"}


def _budget_colours(budgets) -> dict:
    cmap = plt.get_cmap("viridis")
    budgets = sorted(budgets)
    return {b: cmap(i / max(1, len(budgets) - 1) * 0.9) for i, b in enumerate(budgets)}


def _stat_columns(stat: str):
    if stat == "abs":
        return "mean_abs_error", "ci_low", "ci_high"
    if stat == "log10":
        return "mean_log10_error", "log10_ci_low", "log10_ci_high"
    raise ValueError(f"unknown stat {stat!r}; use 'abs' or 'log10'")


def plot_error_vs_h(summary: pd.DataFrame, env: str, ax=None, *, stat: str = "abs", methods=None,
                    legend: bool = True):
    """Error against the (average) step h for one env, one curve per (method, budget).

    stat : ``"abs"`` plots the mean absolute error on a log axis; ``"log10"`` the
        mean of log10 |V̂ − v| on a linear axis (the paper's Figure 2).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.8))
    col, lo, hi = _stat_columns(stat)
    s = summary[(summary["env"] == env) & (summary["n_infeasible"] == 0)]
    colours = _budget_colours(summary.loc[summary["env"] == env, "budget"].unique())
    methods = methods or list(dict.fromkeys(s["method"]))
    for m in methods:
        g = s[s["method"] == m]
        ls = "-" if m.startswith("uniform") else "--" if m.startswith("adaptive") else ":"
        for b, gb in g.groupby("budget"):
            x = gb["param"].to_numpy() if gb["param_name"].iloc[0] == "h" else gb["h_hat"].to_numpy()
            order = np.argsort(x)
            y = gb[col].to_numpy()[order]
            ax.plot(x[order], y, ls, color=colours[b], marker="." if ls != "-" else None, lw=1.4,
                    label=f"{m}, B={b:,}")
            ax.fill_between(x[order], gb[lo].to_numpy()[order], gb[hi].to_numpy()[order],
                            color=colours[b], alpha=0.15, lw=0)
    ax.set_xscale("log")
    if stat == "abs":
        ax.set_yscale("log")
        ax.set_ylabel("mean |V̂ − v|")
    else:
        ax.set_ylabel("mean log10 |V̂ − v|")
    ax.set_xlabel("h (fine steps; adaptive at ĥ(ε))")
    ax.set_title(env)
    if legend:
        ax.legend(fontsize=6, ncol=2)
    return ax


def plot_error_vs_tol(summary: pd.DataFrame, env: str, ax=None, *, method: str = "adaptive",
                      legend: bool = True):
    """Adaptive error against its tolerance ε (symlog axis, so ε = 0 shows), one curve per budget."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.8))
    s = summary[(summary["env"] == env) & (summary["method"] == method) & (summary["n_infeasible"] == 0)]
    colours = _budget_colours(summary.loc[summary["env"] == env, "budget"].unique())
    for b, g in s.groupby("budget"):
        g = g.sort_values("param")
        ax.plot(g["param"], g["mean_abs_error"], "--", marker=".", color=colours[b], label=f"B={b:,}")
        ax.fill_between(g["param"], g["ci_low"], g["ci_high"], color=colours[b], alpha=0.15, lw=0)
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_yscale("log")
    ax.set_xlabel("tolerance ε")
    ax.set_ylabel("mean |V̂ − v|")
    ax.set_title(f"{env}: {method}")
    if legend:
        ax.legend(fontsize=6)
    return ax


def figure1(summary: pd.DataFrame, envs: list[str]):
    """Paper Figure 1: per env, error vs h (top) and adaptive error vs ε (bottom)."""
    fig, axes = plt.subplots(2, len(envs), figsize=(5.2 * len(envs), 7.5), squeeze=False)
    for j, env in enumerate(envs):
        plot_error_vs_h(summary, env, axes[0, j], stat="abs")
        adaptive = [m for m in summary.loc[summary["env"] == env, "method"].unique() if m.startswith("adaptive")]
        if adaptive:
            plot_error_vs_tol(summary, env, axes[1, j], method=adaptive[0])
        else:
            axes[1, j].set_visible(False)
    fig.tight_layout()
    return fig


def figure2(summary: pd.DataFrame, envs: list[str]):
    """Paper Figure 2: one panel per env, mean log10 error vs h, adaptive dashed at ĥ(ε)."""
    n = len(envs)
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4 * rows), squeeze=False)
    for k, env in enumerate(envs):
        plot_error_vs_h(summary, env, axes.flat[k], stat="log10", legend=(k == 0))
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def save(fig, out_dir, stem: str) -> list:
    """Write ``stem.png`` and ``stem.pdf`` into ``out_dir``; returns the paths."""
    from pathlib import Path

    paths = []
    for ext in ("png", "pdf"):
        p = Path(out_dir) / f"{stem}.{ext}"
        fig.savefig(p, dpi=130)
        paths.append(p)
    plt.close(fig)
    return paths
