"""mcquad.plotting draws named curves from arrays onto an Axes."""

import numpy as np

from mcquad import plotting


def test_plot_curves_sorts_by_x_and_shades_intervals():
    ax = plotting.plot_curves({"a": ([4, 1, 2], [40, 10, 20]), "b": ([1, 2], [5, 6])},
                              intervals={"a": ([39, 9, 19], [41, 11, 21])},
                              styles={"b": dict(ls="--", color="red")}, xlabel="h", title="T",
                              xscale=("symlog", {"linthresh": 0.1}), yscale="linear")
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert list(lines["a"].get_xdata()) == [1, 2, 4] and list(lines["a"].get_ydata()) == [10, 20, 40]
    assert lines["b"].get_linestyle() == "--" and lines["b"].get_color() == "red"
    assert len(ax.collections) == 1  # one band, for "a" only
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == 9 and band[:, 1].max() == 41
    assert ax.get_xscale() == "symlog" and ax.get_yscale() == "linear" and ax.get_title() == "T"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b"]


def test_grid_hides_the_panels_beyond_n():
    fig, axes = plotting.grid(4)
    assert axes.shape == (2, 3) and [ax.get_visible() for ax in axes.flat] == [True] * 4 + [False] * 2
    assert np.allclose(fig.get_size_inches(), (5.2 * 3, 4.0 * 2))


def test_plot_curves_leaves_out_what_a_log_axis_cannot_show():
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2)
    nan = np.full(3, np.nan)
    plotting.plot_curves({"tuned": (nan, [1.0, 2.0, 3.0]), "ok": ([1.0, np.nan, 4.0], [0.0, 2.0, 3.0])},
                         intervals={"ok": ([0.5, 1, 1], [2, 3, 4])}, ax=a)
    (line,) = a.get_lines()  # "tuned" has no finite x; "ok" keeps its one point with x > 0 and y > 0
    assert line.get_label() == "ok" and line.get_xdata().tolist() == [4.0]
    plotting.plot_curves({"tuned": (nan, nan)}, ax=b)  # nothing drawable: no log scale, no error
    assert not b.get_lines() and b.get_xscale() == "linear"
    fig.tight_layout()  # log axes without data would raise here
    plt.close(fig)
