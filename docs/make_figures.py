"""Draw the Methods page's pictures: where each sampler puts its points on one real trajectory.

The trajectory is start 0 of ``mcquad/CartPole-v0`` under ``cartpole/drop`` with the smooth reward
sqrt((θmax² − θ²)/θmax²), refined 100 fine steps per base step (5,300 fine steps: the pole
balances, is pushed at 0.9 s and falls at about 1.07 s). Each method runs at a setting that uses
15 to 25 points (mlmc's fine level 69), so the pictures compare where, not how many.

    python docs/make_figures.py            # writes docs/img/method-*.png

The points and values come from the same functions the methods call (:mod:`mcquad.quadrature`,
``schedule_from_pilots`` of ``shared``, the ``learner1d`` peer); nothing is drawn by hand.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "img"


def trajectory():
    from mcquad.collect import collect

    ts = collect("mcquad/CartPole-v0", "cartpole/drop", 8, env_kwargs={"refine": 100, "reward": "smooth"},
                 progress=False)
    return ts, np.asarray(ts[0], np.float64)


def placements(ts, r):
    """``{method: (pivots, value, caption)}`` for one trajectory ``r`` of the set ``ts``."""
    from mcquad import quadrature as q
    from mcquad.experiments.methods.shared import schedule_from_pilots

    out = {}
    res = q.uniform(r, 331)
    out["uniform"] = (res.pivots, res.value, "uniform, h = 331 fine steps")
    res = q.adaptive(r, 64.0)
    out["adaptive"] = (res.pivots, res.value, "adaptive (Algorithm 1), tol = 64")
    res = q.global_adaptive(r, max_points=17)
    out["global"] = (res.pivots, res.value, "global adaptive, max_points = 17")
    res = q.causal(r, 16.0)
    out["causal"] = (res.pivots, res.value, "causal, tol = 16")
    res = q.neighbour(r, max_points=17)
    out["neighbour"] = (res.pivots, res.value, "neighbour, max_points = 17")
    fine = q.global_adaptive(r, max_points=4 * 17 + 1)  # mlmc's fine level, F = 4m + 1
    out["mlmc"] = (fine.pivots, fine.value, "mlmc's fine level: global adaptive, 69 points (coarse: 17)")
    pilots = [q.global_adaptive(np.asarray(ts[m], np.float64), max_points=34).pivots for m in range(1, 5)]
    sched = schedule_from_pilots(pilots, 17)
    res = q.fixed(r, sched)
    out["shared"] = (res.pivots, res.value, "shared: 17 points from 4 pilots' pivots, the same for every draw")
    try:
        import adaptive  # noqa: F401  (python-adaptive, the adaptive extra)
    except ImportError:
        return out
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from peers import learner1d_steps  # the learner1d sampler's steps, point by point

    piv = np.asarray(list(learner1d_steps(r, 17))[-1], np.int64)
    out["learner1d"] = (piv, q.fixed(r, piv).value, "python-adaptive's Learner1D (peer), 17 points")
    return out


def draw(r, dt, pivots, value, caption, truth, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 2.4), constrained_layout=True)
    t = np.arange(len(r)) * dt
    ax.plot(t, r, color="0.6", lw=1, label="reward rate (every fine step)")
    piv = np.sort(np.asarray(pivots, np.int64))
    ax.plot(t[piv], r[piv], "o-", ms=4, lw=0.8, color="C0", label=f"{len(piv)} points observed")
    ax.set_xlabel("time (fine steps)")
    ax.set_ylabel("reward")
    ax.set_title(f"{caption}: error {value - truth:+.3g} of the return {truth:.5g}", fontsize=9)
    ax.legend(loc="lower left", fontsize=8, frameon=False)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=OUT, help="directory of the PNGs (default: docs/img)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from mcquad import quadrature as q

    ts, r = trajectory()
    truth = q.full(r)
    for name, (pivots, value, caption) in placements(ts, r).items():
        path = args.out / f"method-{name}.png"
        draw(r, ts.dt, pivots, value, caption, truth, path)
        print(f"{name:10s} {len(pivots):3d} points, error {value - truth:+.4g} -> {path}")


if __name__ == "__main__":
    main()
