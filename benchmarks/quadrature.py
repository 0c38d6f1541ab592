"""Speed of mcquad.quadrature, measured side by side in one run and printed as ratios.

    python benchmarks/quadrature.py [--starts 200] [--length 50000] [--ref-starts 3]

1. ``adaptive(r, 0)`` on one 50,000-sample trajectory vs ``numpy.trapezoid(r)``  (target <= 3x).
2. ``adaptive_many`` on 200 x 50,000 at a tolerance observing ~500 points each vs
   the pure-Python recursive reference of mcquad.testing.reference, per trajectory (target >= 300x).
3. ``uniform_many`` at the step giving ~500 points vs the reference, and ``full_many`` vs numpy.

Numba compilation is excluded (every kernel is called once before timing).
Each timing is the best of several rounds, all functions timed in every round
(the machine is shared: interleaving keeps the ratios comparable).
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


def timings(fns: dict, rounds: int = 7) -> dict:
    """Best time per call of each ``name: (fn, calls_per_round)``, measured interleaved.

    Every round times each function once, so on a shared machine a burst of
    load hits all of them alike and the printed ratios stay comparable.
    """
    out = {name: np.inf for name in fns}
    for _ in range(rounds):
        for name, (fn, number) in fns.items():
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            out[name] = min(out[name], (time.perf_counter() - t0) / number)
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
    t = timings({"np": (lambda: np.trapezoid(r), 20), "ad0": (lambda: q.adaptive(r, 0.0), 20),
                 "full": (lambda: q.full(r), 20)}, rounds=15)
    t_np, t_ad0, t_full = t["np"], t["ad0"], t["full"]
    print(f"[1] L={L:,} float64, tol=0")
    print(f"    numpy.trapezoid       {t_np * 1e6:9.1f} us")
    print(f"    quadrature.adaptive   {t_ad0 * 1e6:9.1f} us   ratio {t_ad0 / t_np:5.2f}x numpy "
          "(target <= 3x)")
    print(f"    quadrature.full       {t_full * 1e6:9.1f} us   ratio {t_full / t_np:5.2f}x numpy")

    # 2. batch adaptive at ~500 points per trajectory vs the recursive reference
    X = ref.smooth_rewards(rng, S, L)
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
        _, nu = q.uniform_many(loaded, h)
        # Grouped so that a group's functions share the cache state they run in:
        # the 40 MB scans and numpy passes would evict what the kernels touch.
        t = timings({
            "ref": (lambda: [ref.adaptive(ts[s], tol) for s in range(nref)], 1),
            "ser": (lambda: q.adaptive_many(loaded, tol), 3),
            "par": (lambda: q.adaptive_many(loaded, tol, parallel=True), 3),
        })
        t.update(timings({
            "uref": (lambda: [ref.uniform(ts[s], h) for s in range(nref)], 1),
            "user": (lambda: q.uniform_many(loaded, h), 3),
            "upar": (lambda: q.uniform_many(loaded, h, parallel=True), 3),
        }))
        t.update(timings({
            "one": (lambda: [q.adaptive(ts[s], tol) for s in range(S)], 1),
            "scan": (lambda: q.validate.validate(trajectories=ts), 1),
            "mem": (lambda: q.adaptive_many(ts, tol), 1),
            "fnp": (lambda: np.trapezoid(X, axis=1), 1),
            "fm": (lambda: q.full_many(loaded), 1),
        }, rounds=5))
        t_ref, t_uref = t["ref"] / nref, t["uref"] / nref
        t_one, t_scan, t_mem, t_ser, t_par, t_user, t_upar, t_fnp, t_fm = (
            t[k] / S for k in ("one", "scan", "mem", "ser", "par", "user", "upar", "fnp", "fm"))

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
    for label, tu in (("serial  ", t_user), ("parallel", t_upar)):
        print(f"    uniform_many {label}               {tu * 1e6:9.2f} us/traj {t_uref / tu:6.0f}x faster")
    print(f"    full_many vs numpy.trapezoid(X, axis=1): {t_fm * 1e6:.1f} vs {t_fnp * 1e6:.1f} us/traj "
          f"(ratio {t_fm / t_fnp:.2f}x)")

if __name__ == "__main__":
    main()
