"""Which interval holds the fine-grid value at few points per trajectory?  The candidates side by side.

On one set (default: compare's smooth CartPole, 100 starts at refine 100) and a few (method, budget)
cells, T budgeted trials each, every candidate interval's coverage of the pool's fine-grid value v
and its mean half-width:

- ``mc``: Student t over the M returns (the Monte-Carlo error alone);
- ``embedded``: the method's own coarser twin on a subset of its points (uniform 2h, global at half
  the points: free) bounds the bias under the saturation assumption, ``|β| <= |E(ĝ - ĝ_coarse)|``:
  ``V̂ ± (|d̄| + t sqrt(s²/M + s_d²/M))``;
- ``probe`` (mcquad's default, ``interval="total"``): 16 probe starts against the reference level,
  observed beside the budget (their points reported);
- ``corrected``: the same probe charged to the budget, the estimate corrected by it;
- ``bq``: Bayesian quadrature per trajectory (emukit, :mod:`mcquad.peers.bq`) at the method's mean
  points per trajectory, ``V̂ ± (t_{M-1} s/√M + z mean(std))``: its posterior standard deviations
  taken as the bound of a bias shared by every trajectory (needs the ``bq`` extra);
- ``rhee-glynn``: the randomized single-term estimator over global adaptive levels of 2^k + 1 points
  (k = 1 .. up to the whole trajectory), ``Z = ĝ_0 + (ĝ_N - ĝ_{N-1}) / p_N`` with
  ``p_k ∝ 2^{-1.5 k}``: unbiased for the fine-grid value, Student t over its draws, charged ``m_N``.

    MCQUAD_DATA_DIR=data python benchmarks/intervals.py [--trials 300] [--n-starts 100] [--refine 100]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from scipy import stats

from mcquad import quadrature as quad
from mcquad.collect import collect
from mcquad.estimator import budgeted_trials, interval, probe, reference_table, trial_generators
from mcquad.experiments.methods import get_method


def run_embedded(vals, coarse, costs, budget, T, key):
    """The embedded bound's intervals over T trials: ``(estimates, half-widths)``."""
    S = len(vals)
    est, half = np.full(T, np.nan), np.full(T, np.nan)
    for t, g in enumerate(trial_generators(T, key, budget)):
        draws = g.integers(0, S, size=budget // int(costs.min()) + 1)
        m = int(np.searchsorted(np.cumsum(costs[draws]), budget, side="right"))
        if m < 2:
            continue
        x, d = vals[draws[:m]], (vals - coarse)[draws[:m]]
        tq = stats.t.ppf(0.975, m - 1)
        est[t] = x.mean()
        half[t] = abs(d.mean()) + tq * np.sqrt(x.var(ddof=1) / m + d.var(ddof=1) / m)
    return est, half


def run_rhee_glynn(ts, budget, T, key, *, base_points=3, rate=1.5):
    """Single-term randomized multilevel trials: ``(estimates, half-widths, mean points per draw)``."""
    L = int(ts.lengths.max())
    ms = [base_points]
    while ms[-1] < L:
        ms.append(min(2 * ms[-1] - 1, L))
    levels = [quad.global_adaptive_many(ts, max_points=m) for m in ms]
    full = quad.full_many(ts)
    levels[-1] = (full, levels[-1][1])  # the last level observes every point: the fine-grid value
    K = len(ms) - 1
    p = 2.0 ** (-rate * np.arange(1, K + 1))
    p /= p.sum()
    S = len(full)
    est, half, pts = np.full(T, np.nan), np.full(T, np.nan), []
    for t, g in enumerate(trial_generators(T, key, budget)):
        z, spent = [], 0
        while True:
            s, k = int(g.integers(0, S)), int(g.choice(K, p=p)) + 1
            c = int(levels[k][1][s])
            if spent + c > budget:
                break
            spent += c
            z.append(levels[0][0][s] + (levels[k][0][s] - levels[k - 1][0][s]) / p[k - 1])
        if len(z) >= 2:
            z = np.asarray(z)
            est[t], half[t] = z.mean(), stats.t.ppf(0.975, len(z) - 1) * z.std(ddof=1) / np.sqrt(len(z))
            pts.append(spent / len(z))
    return est, half, float(np.mean(pts)) if pts else np.nan


def run_bq(ts, n_points, budget, T, key):
    """Bayesian-quadrature trials: ``(estimates, half-widths, bias of the pool's BQ values)``."""
    from mcquad.peers.bq import bq_many

    res = bq_many(ts, n_points, dt=ts.dt)
    tr = budgeted_trials(res.values, res.n_points, budget, trial_generators(T, *key, budget, "bq"))
    mc = interval(tr.estimate, tr.std, tr.n_trajectories, kind="mc")
    return tr.estimate, mc.half_width + stats.norm.ppf(0.975) * res.std.mean(), res.values


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--n-starts", type=int, default=100)
    ap.add_argument("--refine", type=int, default=100)
    ap.add_argument("--data", default=os.environ.get("MCQUAD_DATA_DIR", "data"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    out = Path(args.data) / f"intervals-cartpole-smooth-{args.n_starts}-r{args.refine}"
    ts = collect("mcquad/CartPole-v0", "cartpole/drop", args.n_starts, out=out, progress=False,
                 env_kwargs={"refine": args.refine, "reward": "smooth"})
    v = float(quad.full_many(ts).mean())
    T = args.trials
    print(f"smooth CartPole, {len(ts)} starts, refine {args.refine}, v = {v:.4f}, {T} trials per cell")
    cells = [("uniform", 1024, 2048, 5000), ("uniform", 256, 512, 20000), ("global", 5, 3, 5000),
             ("global", 9, 5, 20000), ("global", 17, 9, 40000)]
    try:
        import emukit  # noqa: F401  (the bq extra)
        with_bq = True
    except ImportError:
        with_bq = False
    print("| method | B | bias | mc | embedded | probe (+points/trial) | corrected | rhee-glynn (points/draw) |"
          + (" bq (bias) |" if with_bq else ""))
    print("|---|---|---|---|---|---|---|---|" + ("---|" if with_bq else ""))
    for name, param, coarse_param, budget in cells:
        run = (lambda p: quad.uniform_many(ts, p)) if name == "uniform" else \
            (lambda p: quad.global_adaptive_many(ts, max_points=p))
        vals, costs = run(param)
        coarse, _ = run(coarse_param)
        key = ("intervals", name, param)
        tr = budgeted_trials(vals, costs, budget, trial_generators(T, *key, budget))
        mc = interval(tr.estimate, tr.std, tr.n_trajectories, kind="mc")
        ref = reference_table(ts, float(costs.mean()))
        pr = probe([((1.0, vals, costs),)] * T, ref, trial_generators(T, *key, budget, "probe"))
        tot = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr)
        e_est, e_half = run_embedded(vals, coarse, costs, budget, T, key)
        res = get_method("corrected").trials(ts, param, budget, trial_generators(T, *key, budget, "c"), dt=ts.dt,
                                             gamma=1.0, base=name)
        ok = res.trials.feasible
        if ok.any():
            civ = interval(res.details["uncorrected"][ok], res.trials.std[ok], res.trials.n_trajectories[ok],
                           probe=_take(res.details["probe"], ok), correct=True)
            corr = f"{civ.covers(v).mean():.0%} ± {np.mean(civ.half_width):.3g}"
        else:
            corr = "infeasible"
        rg_est, rg_half, rg_pts = run_rhee_glynn(ts, budget, T, key)
        rg_ok = np.isfinite(rg_est)
        rg = (f"{np.mean(np.abs(rg_est[rg_ok] - v) <= rg_half[rg_ok]):.0%} ± {np.mean(rg_half[rg_ok]):.3g} "
              f"({rg_pts:.0f})" if rg_ok.any() else "infeasible")
        e_ok = np.isfinite(e_est)
        print(f"| {name} {param} | {budget:,} | {vals.mean() - v:+.3g} | {mc.covers(v).mean():.0%} ± "
              f"{np.mean(mc.half_width):.3g} | {np.mean(np.abs(e_est[e_ok] - v) <= e_half[e_ok]):.0%} ± "
              f"{np.mean(e_half[e_ok]):.3g} | {tot.covers(v).mean():.0%} ± {np.mean(tot.half_width):.3g} "
              f"(+{np.mean(pr.points):,.0f}) | {corr} | {rg} |" + (_bq_cell(ts, costs, budget, T, key, v)
                                                                  if with_bq else ""))
    print(f"cells: coverage ± mean half-width; {time.perf_counter() - t0:.0f} s")


def _bq_cell(ts, costs, budget, T, key, v):
    est, half, vals = run_bq(ts, int(round(float(costs.mean()))), budget, T, key)
    ok = np.isfinite(est)
    if not ok.any():
        return " infeasible |"
    return (f" {np.mean(np.abs(est[ok] - v) <= half[ok]):.0%} ± {np.mean(half[ok]):.3g} "
            f"({vals.mean() - v:+.3g}) |")


def _take(pr, ok):
    from mcquad.estimator import Probe

    return Probe(pr.bias[ok], pr.bias_se[ok], pr.residual[ok], pr.points[ok], pr.n)


if __name__ == "__main__":
    main()
