"""mcquad's samplers against python-adaptive's Learner1D at equal budget, on Gymnasium's Pendulum-v1.

A pool of trajectories of a hand-written PD policy is simulated once (every reward kept); each
method's per-trajectory (estimate, cost) table on the pool is resampled by the budgeted estimator
(mcquad.estimator.budgeted_trials, as `reproduce compare` does) at budget B, and the mean
absolute error against the pool's full-grid value is reported at each method's best parameter
(an oracle choice, the same for every method), next to Learner1D's.  The last lines say how many
reward calls evaluating every step needs for the error the best method reaches at B.

    python benchmarks/evaluate_peer.py [--pool 2000] [--budget 20000] [--trials 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mcquad import quadrature as quad
from mcquad.envs import env_class
from mcquad.estimator import budgeted_trials, trial_generators
from mcquad.experiments.methods import resolve

GRIDS = {
    "uniform": [1, 2, 4, 8, 16, 32, 64],
    "uniform-simpson": [2, 4, 8, 16, 32, 64],
    "adaptive": [10.0**k for k in range(-4, 1)],
    "adaptive-simpson": [10.0**k for k in range(-5, 0)],
    "global": [3, 5, 9, 17, 33, 65],
    "global-simpson": [3, 5, 9, 17, 33, 65],
    "causal": [10.0**k for k in range(-5, 0)],
    "neighbour": [3, 5, 9, 17, 33, 65],
    "learner1d": [3, 5, 9, 17, 33, 65],
}


def pd_policy(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pool", type=int, default=2000)
    ap.add_argument("--budget", type=int, default=20000)
    ap.add_argument("--trials", type=int, default=200)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cls = env_class("Pendulum-v1")
    pool = cls.rollout_batch(np.arange(10**6, 10**6 + args.pool), pd_policy)
    dt = cls.fine_dt()
    truth = float(quad.full_many(pool, dt=dt).mean())
    print(
        f"Pendulum-v1, PD policy: pool of {args.pool} trajectories x {len(pool[0])} steps, dt {dt}, "
        f"full-grid value {truth:.4f} (simulated in {time.perf_counter() - t0:.0f} s)"
    )

    def error(method, param, budget):
        m, opts = resolve(method)  # a name, or an alias such as uniform-simpson
        v, n = m.per_start(pool, param, dt=dt, gamma=1.0, **opts)
        tr = budgeted_trials(v, n, budget, trial_generators(args.trials, "peer", method, param, budget))
        return float(np.nanmean(np.abs(tr.estimate - truth))), float(n.mean())

    rows = {}
    for method, grid in GRIDS.items():
        t1 = time.perf_counter()
        errs = [(error(method, p, args.budget), p) for p in grid]
        (err, pts), p = min(errs)
        rows[method] = (err, p, pts, time.perf_counter() - t1)
    ref = rows["learner1d"][0]
    print(f"\nB = {args.budget:,}, {args.trials} trials, each method at its best parameter:")
    print(
        f"  {'method':17s} {'mean |err|':>11s} {'/ l1d':>6s} {'param':>8s} {'points/traj':>11s} {'s':>6s}"
    )
    for method, (err, p, pts, secs) in sorted(rows.items(), key=lambda kv: kv[1][0]):
        print(f"  {method:17s} {err:12.4f} {err / ref:10.2f}x {p:8.3g} {pts:11.1f} {secs:6.1f}")
    best = min(rows, key=lambda m: rows[m][0])
    # Every step observed (uniform h = 1): error against budget, to find the budget of the same error.
    budgets = [args.budget * k for k in (1, 2, 4, 8, 16, 32, 64)]
    full = [error("uniform", 1, b)[0] for b in budgets]
    target = rows[best][0]
    need = next((b for b, e in zip(budgets, full) if e <= target), None)
    print(
        f"\nevery step observed: mean |err| {', '.join(f'{e:.4f} at B={b:,}' for b, e in zip(budgets, full))}"
    )
    if need:
        print(
            f"{best} at B = {args.budget:,} reaches {target:.4f}; every-step evaluation needs B = {need:,} "
            f"for that error: {need / args.budget:.0f}x the reward calls"
        )
    else:
        print(
            f"{best} at B = {args.budget:,} reaches {target:.4f}; every-step evaluation does not reach it "
            f"by B = {budgets[-1]:,} (> {budgets[-1] / args.budget:.0f}x the reward calls)"
        )


if __name__ == "__main__":
    main()
