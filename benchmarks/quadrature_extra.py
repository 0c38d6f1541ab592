"""Error against points per trajectory for every quadrature method, on smooth synthetic rewards.

    python benchmarks/quadrature_extra.py [--starts 50] [--length 50000] [--seed 0] [--signal smooth]

Signals: S trajectories of L samples, a level plus six random slow sinusoids
(MuJoCo-like smooth reward rates, float32), dt = 1 (fine steps); ``--signal bump``
adds a Gaussian bump of height 3 and width 300 samples at a random place
(a localised feature), ``--signal jump`` a step of height 1 at a random place.  Each method
is run over a grid of its parameter (h, tol or max_points); for each budget n
the table shows the method's best mean |estimate - G| over the parameter
values whose mean point count is <= n (the oracle-best parameter at that
budget), as a ratio to the best uniform trapezoid's.  Last column: time per
trajectory of the batch kernel at its ~128-point setting (serial).

Then the speed of the compiled kernels against the pure-Python references of
mcquad.testing.reference on the same trajectories, as ratios measured
side by side (Numba compilation excluded; best of several repeats).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from mcquad import TrajectorySet
from mcquad import quadrature as q
from mcquad.testing import reference as ref  # the slow pure-Python references

BUDGETS = (16, 32, 64, 128, 256, 512, 1024)


def methods(L):
    hs = np.unique(np.geomspace(1, (L - 1) / 8, 60).astype(int))
    tols = np.geomspace(1e-7, 1e7, 70)
    mps = np.unique(np.geomspace(5, 2048, 60).astype(int))
    return {
        "uniform trapezoid": (hs, lambda ts, h: q.uniform_many(ts, int(h))),
        "uniform simpson": (hs, lambda ts, h: q.uniform_many(ts, int(h), rule="simpson")),
        "adaptive trapezoid (fine)": (tols, lambda ts, t: q.adaptive_many(ts, t)),
        "adaptive simpson (fine)": (tols, lambda ts, t: q.adaptive_many(ts, t, rule="simpson")),
        "adaptive simpson (richardson)": (tols, lambda ts, t: q.adaptive_many(ts, t, rule="simpson",
                                                                             accept="richardson")),
        "global trapezoid": (mps, lambda ts, m: q.global_adaptive_many(ts, max_points=int(m))),
        "global simpson": (mps, lambda ts, m: q.global_adaptive_many(ts, max_points=int(m), rule="simpson")),
        "causal trapezoid": (tols, lambda ts, t: q.causal_many(ts, t)),
        "causal simpson": (tols, lambda ts, t: q.causal_many(ts, t, rule="simpson")),
    }


def best_time(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=50)
    ap.add_argument("--length", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--signal", choices=("smooth", "bump", "jump"), default="smooth")
    args = ap.parse_args(argv)
    S, L = args.starts, args.length
    rng = np.random.default_rng(args.seed)
    X = ref.smooth_rewards(rng, S, L)
    where = rng.uniform(0.1, 0.9, size=(S, 1)) * L
    if args.signal == "bump":
        X += (3 * np.exp(-((np.arange(L) - where) / 300.0) ** 2)).astype(np.float32)
    elif args.signal == "jump":
        X += (np.arange(L) > where).astype(np.float32)
    ts = TrajectorySet.from_list(list(X), dtype=np.float32)
    G = q.full_many(ts)
    rows = {}
    for name, (grid, run) in methods(L).items():
        pts, errs = [], []
        for p in grid:
            v, n = run(ts, p)
            pts.append(n.mean())
            errs.append(np.abs(v - G).mean())
        pts, errs = np.array(pts), np.array(errs)
        k = int(np.argmin(np.abs(np.log(pts / 128))))
        t = best_time(lambda: run(ts, grid[k])) / S
        rows[name] = (pts, errs, t)

    def best(name, n):
        pts, errs, _ = rows[name]
        ok = pts <= n
        return errs[ok].min() if ok.any() else np.nan

    base = {n: best("uniform trapezoid", n) for n in BUDGETS}
    print(f"{S} {args.signal} trajectories x {L:,} samples (float32, dt = 1); "
          f"mean |G| = {np.abs(G).mean():.4g}")
    print("mean |error| of the best parameter with mean points <= n, as a ratio to uniform trapezoid")
    head = "".join(f"{n:>9d}" for n in BUDGETS)
    print(f"{'method':31s}{head}   us/traj")
    print(f"{'uniform trapezoid (abs error)':31s}" + "".join(f"{base[n]:9.2g}" for n in BUDGETS))
    for name in rows:
        cells = "".join(f"{best(name, n) / base[n]:9.3g}" for n in BUDGETS)
        print(f"{name:31s}{cells}   {rows[name][2] * 1e6:7.1f}")

    nref = 3
    rs = [np.asarray(ts[s]) for s in range(nref)]
    tmp = tempfile.TemporaryDirectory()
    # A loaded (memory-mapped) set, as sweeps see it: its finiteness scan is done once and
    # remembered, so the calls time the kernels rather than the input check.
    sub = TrajectorySet.load(TrajectorySet.from_list(rs, dtype=np.float32).save(Path(tmp.name) / "set"))
    piv = q.uniform(rs[0], (L - 1) // 127).pivots
    cases = {  # tolerances giving ~100-1000 points on these signals
        "adaptive simpson, tol=10": (lambda r: ref.adaptive_simpson(r, 10.0),
                                     lambda: q.adaptive_many(sub, 10.0, rule="simpson")),
        "global trapezoid, 128 points": (lambda r: ref.global_ref(r, None, 128),
                                         lambda: q.global_adaptive_many(sub, max_points=128)),
        "global simpson, 128 points": (lambda r: ref.global_ref(r, None, 128, rule="simpson"),
                                       lambda: q.global_adaptive_many(sub, max_points=128, rule="simpson")),
        "causal trapezoid, tol=10": (lambda r: ref.causal_ref(r, 10.0), lambda: q.causal_many(sub, 10.0)),
        "causal simpson, tol=10": (lambda r: ref.causal_ref(r, 10.0, rule="simpson"),
                                   lambda: q.causal_many(sub, 10.0, rule="simpson")),
        "fixed, 128 pivots": (lambda r: sum(ref.Q(r, a, b, 1.0, 1.0) for a, b in zip(piv[:-1], piv[1:])),
                              lambda: q.fixed_many(sub, piv)),
    }
    print(f"speed per trajectory ({nref} trajectories): pure-Python reference vs the compiled batch form")
    for name, (slow, fast) in cases.items():
        values, counts = fast()  # compiles outside the timing
        expected = [slow(r) for r in rs]
        assert values.tolist() == [e[0] if isinstance(e, tuple) else e for e in expected]  # bitwise
        t_slow = best_time(lambda: [slow(r) for r in rs], repeat=3) / nref
        t_fast = best_time(fast, repeat=9) / nref
        print(f"  {name:30s} points {counts.mean():6.0f}   reference {t_slow * 1e6:9.1f} us   "
              f"compiled {t_fast * 1e6:7.1f} us   {t_slow / t_fast:6.0f}x faster")
    tmp.cleanup()


if __name__ == "__main__":
    main()
