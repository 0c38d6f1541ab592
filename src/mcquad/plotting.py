"""Plot primitives over plain arrays.

Every drawing function takes ``ax=None`` (a new figure is made) and returns the Axes.

They know nothing of sweeps, methods or result tables: callers pass one curve per
name as arrays (:mod:`mcquad.experiments.figures` builds them from a sweep's summary).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def budget_colours(budgets: Sequence) -> dict:
    """One viridis colour per budget, from dark (smallest) to light: ``{budget: RGBA}``."""
    cmap = plt.get_cmap("viridis")
    budgets = sorted(budgets)
    return {b: cmap(i / max(1, len(budgets) - 1) * 0.9) for i, b in enumerate(budgets)}


def plot_curves(curves: Mapping[str, tuple], *, intervals: Mapping[str, tuple] | None = None,
                styles: Mapping[str, dict] | None = None, ax=None, xscale: str | tuple = "log",
                yscale: str = "log", xlabel: str = "", ylabel: str = "", title: str = "",
                legend: bool | dict = True):
    """One line per name: ``curves[name] = (x (n,), y (n,))``, drawn in the order of ``x``.

    intervals : ``{name: (low (n,), high (n,))}``, drawn as shaded bands in the curve's colour.
    styles : ``{name: matplotlib line keyword arguments}`` (``color``, ``ls``, ``marker``, ``lw``).
    xscale : a scale name, or ``(name, keyword arguments)`` (e.g. ``("symlog", {"linthresh": 0.1})``).
    legend : False for none, True or a dict of ``Axes.legend`` keyword arguments.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.8))
    intervals, styles = intervals or {}, styles or {}
    scale, kw = (xscale, {}) if isinstance(xscale, str) else xscale
    drawn = 0
    for name, (x, y) in curves.items():
        x, y = np.asarray(x, float), np.asarray(y, float)
        # points a scale cannot show (NaN, e.g. a self-tuning method's step ĥ; <= 0 on a log axis) are left out
        keep = np.isfinite(x) & np.isfinite(y)
        keep &= (x > 0) if scale == "log" else True
        keep &= (y > 0) if yscale == "log" else True
        if not keep.any():
            continue
        order = np.argsort(x[keep], kind="stable")
        xs, ys = x[keep][order], y[keep][order]
        line, = ax.plot(xs, ys, label=name, **styles.get(name, {}))
        if name in intervals:
            lo, hi = (np.asarray(v, float)[keep][order] for v in intervals[name])
            ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        drawn += 1
    if drawn:
        ax.set_xscale(scale, **kw)
        ax.set_yscale(yscale)
    else:
        ax.text(0.5, 0.5, "nothing to plot on these axes", transform=ax.transAxes, ha="center", va="center")
        legend = False
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend:
        ax.legend(**(legend if isinstance(legend, dict) else {}))
    return ax


def grid(n: int, *, rows: int | None = None, cols: int | None = None, size=(5.2, 4.0)):
    """A figure of ``n`` panels, ``rows`` x ``cols`` (those beyond ``n`` hidden): ``(fig, axes)``."""
    cols = cols or (min(3, n) if rows is None else int(np.ceil(n / rows)))
    rows = rows or int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), squeeze=False)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, axes


def save(fig, out_dir, stem: str) -> list:
    """Write ``stem.png`` and ``stem.pdf`` into ``out_dir`` and close ``fig``; returns the paths."""
    from pathlib import Path

    paths = []
    for ext in ("png", "pdf"):
        p = Path(out_dir) / f"{stem}.{ext}"
        fig.savefig(p, dpi=130)
        paths.append(p)
    plt.close(fig)
    return paths
