"""Speed of mcquad.quadrature, measured side by side in one run and printed as ratios.

    python benchmarks/quadrature.py [--starts 200] [--length 50000] [--ref-starts 3]

1. ``adaptive(r, 0)`` on one 50,000-sample trajectory vs ``numpy.trapezoid(r)``  (target <= 3x).
2. ``adaptive_many`` on 200 x 50,000 at a tolerance observing ~500 points each vs
   the pure-Python recursive reference of tests/reference.py, per trajectory (target >= 300x).
3. ``uniform_many`` at the step giving ~500 points vs the reference, and ``full_many`` vs numpy.

Numba compilation is excluded (every kernel is called once before timing).
Each timing is the best of several repeats (the machine is shared).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference as ref  # noqa: E402

from mcquad import TrajectorySet  # noqa: E402
from mcquad import quadrature as q  # noqa: E402


def best(fn, repeat=7, number=1):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def smooth_rewards(rng, S, L):
    """Smooth, MuJoCo-like reward rates: a level plus a few random slow oscillations, float32."""
    t = np.arange(L) / L
    k = 6
    amp = rng.normal(size=(S, k)) / np.arange(1, k + 1)
    freq = rng.uniform(1, 40, size=(S, k))
    phase = rng.uniform(0, 2 * np.pi, size=(S, k))
    out = np.ones((S, L), dtype=np.float32)
    for m in range(k):
        out += (amp[:, m:m + 1] * np.sin(2 * np.pi * freq[:, m:m + 1] * t + phase[:, m:m + 1])).astype(np.float32)
    return out


def tol_for_points(ts, target):
    """Bisect (in log tol) for the tolerance whose mean point count is about ``target``."""
    lo, hi = 1e-6, 1e6
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        n = q.adaptive_many(ts, mid)[1].mean()
        lo, hi = (mid, hi) if n > target else (lo, mid)
    return np.sqrt(lo * hi)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=200)
    ap.add_argument("--length", type=int, default=50_000)
    ap.add_argument("--ref-starts", type=int, default=3, help="trajectories timed with the slow reference")
    ap.add_argument("--points", type=int, default=500)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    S, L = args.starts, args.length

    # 1. single trajectory at tol = 0 vs numpy.trapezoid
    r = rng.normal(size=L)
    assert abs(q.adaptive(r, 0.0).value - np.trapezoid(r)) < 1e-9 * np.abs(r).sum()
    t_np = best(lambda: np.trapezoid(r), repeat=9, number=50)
    t_ad0 = best(lambda: q.adaptive(r, 0.0), repeat=9, number=50)
    t_full = best(lambda: q.full(r), repeat=9, number=50)
    print(f"[1] L={L:,} float64, tol=0")
    print(f"    numpy.trapezoid       {t_np * 1e6:9.1f} us")
    print(f"    quadrature.adaptive   {t_ad0 * 1e6:9.1f} us   ratio {t_ad0 / t_np:5.2f}x numpy (target <= 3x)")
    print(f"    quadrature.full       {t_full * 1e6:9.1f} us   ratio {t_full / t_np:5.2f}x numpy")

    # 2. batch adaptive at ~500 points per trajectory vs the recursive reference
    X = smooth_rewards(rng, S, L)
    ts = TrajectorySet.from_list(list(X), dtype=np.float32)
    tol = tol_for_points(ts, args.points)
    h = max(1, (L - 1) // (args.points - 1))
    nref = args.ref_starts
    with tempfile.TemporaryDirectory() as tmp:
        # A loaded (memory-mapped, read-only) set, as sweeps see it: its finiteness
        # scan is done once per set and remembered, so calls time the kernels.
        loaded = TrajectorySet.load(ts.save(Path(tmp) / "set"))
        v, n = q.adaptive_many(loaded, tol)
        assert np.array_equal(v, q.adaptive_many(ts, tol)[0])
        for s in range(nref):  # the fast path and the reference agree bitwise
            assert ref.adaptive(ts[s], tol)[0] == v[s]
        t_ref = best(lambda: [ref.adaptive(ts[s], tol) for s in range(nref)], repeat=3) / nref
        t_one = best(lambda: [q.adaptive(ts[s], tol) for s in range(S)], repeat=3) / S
        t_scan = best(lambda: q.validate.validate(trajectories=ts)) / S
        t_mem = best(lambda: q.adaptive_many(ts, tol)) / S
        t_ser = best(lambda: q.adaptive_many(loaded, tol)) / S
        t_par = best(lambda: q.adaptive_many(loaded, tol, parallel=True), repeat=15) / S

        _, nu = q.uniform_many(loaded, h)
        t_uref = best(lambda: [ref.uniform(ts[s], h) for s in range(nref)], repeat=3) / nref
        t_user = best(lambda: q.uniform_many(loaded, h)) / S
        t_upar = best(lambda: q.uniform_many(loaded, h, parallel=True), repeat=15) / S
        t_fnp = best(lambda: np.trapezoid(X, axis=1), repeat=5) / S
        t_fm = best(lambda: q.full_many(loaded), repeat=5) / S
        del loaded

    print(f"[2] adaptive_many, {S} x {L:,} float32, tol={tol:.4g}, mean points {n.mean():.0f}")
    print(f"    reference (pure Python, {nref} traj)  {t_ref * 1e6:9.1f} us/traj "
          f"({t_ref / n[:nref].mean() * 1e6:.2f} us/point)")
    print(f"    adaptive, one call per traj         {t_one * 1e6:9.2f} us/traj {t_ref / t_one:6.0f}x faster")
    print(f"    adaptive_many, loaded set, serial   {t_ser * 1e6:9.2f} us/traj {t_ref / t_ser:6.0f}x faster"
          " (target >= 300x)")
    print(f"    adaptive_many, loaded set, parallel {t_par * 1e6:9.2f} us/traj {t_ref / t_par:6.0f}x faster")
    print(f"    adaptive_many, in-memory set        {t_mem * 1e6:9.2f} us/traj {t_ref / t_mem:6.0f}x faster"
          f" (rescans every sample for NaN/inf: {t_scan * 1e6:.1f} us/traj of it)")
    print(f"[3] uniform_many, h={h}, points {nu.mean():.0f}, loaded set")
    print(f"    reference                           {t_uref * 1e6:9.1f} us/traj")
    print(f"    uniform_many serial                 {t_user * 1e6:9.2f} us/traj {t_uref / t_user:6.0f}x faster")
    print(f"    uniform_many parallel               {t_upar * 1e6:9.2f} us/traj {t_uref / t_upar:6.0f}x faster")
    print(f"    full_many vs numpy.trapezoid(X, axis=1): {t_fm * 1e6:.1f} vs {t_fnp * 1e6:.1f} us/traj "
          f"(ratio {t_fm / t_fnp:.2f}x)")

if __name__ == "__main__":
    main()
