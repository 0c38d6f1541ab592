"""Does `mcquad evaluate`'s interval cover the full-grid value?  Gymnasium's Pendulum-v1, PD policy.

The full-grid value is the mean trapezoid return over every reward of --reference trajectories
(seeds from 10^7 on, disjoint from the runs').  Then `mcquad evaluate Pendulum-v1 --budget B --json`
runs --runs times (run k from seed k * 10^5, so no two runs share a trajectory) and the runs whose
interval holds the value are counted.  Finally one run per method with a counting reward function
checks evaluations == points charged <= B.

    python benchmarks/evaluate_coverage.py [--budget 20000] [--runs 20] [--reference 10000] [--method auto]
        [--param X] [--interval total|mc] [--value V] [--no-counting]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mcquad import quadrature as quad
from mcquad.envs import env_class
from mcquad.evaluate import evaluate
from mcquad.experiments.methods import METHODS, resolve

POLICY = """import numpy as np
def policy(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)
"""
PARAMS = {
    "uniform": 8,
    "uniform-simpson": 8,
    "adaptive": 0.01,
    "adaptive-coarse": 0.01,
    "adaptive-simpson": 0.01,
    "global": 17,
    "global-simpson": 17,
    "causal": 0.001,
    "causal-simpson": 0.001,
    "shared": 17,
    "neighbour": 17,
    "learner1d": 17,
    "auto": 0.2,
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=20000)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--reference", type=int, default=10000)
    ap.add_argument("--method", default="auto")
    ap.add_argument("--value", type=float, default=None, help="the full-grid value, if already known")
    ap.add_argument("--param", type=float, default=None, help="the method's parameter (default: PARAMS)")
    ap.add_argument("--interval", choices=("total", "mc"), default="total")
    ap.add_argument("--no-counting", action="store_true", help="skip the counting-reward check")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    (tmp / "pd.py").write_text(POLICY)
    sys.path.insert(0, str(tmp))
    import pd

    if args.value is None:
        t0 = time.perf_counter()
        cls = env_class("Pendulum-v1")
        returns = np.concatenate(
            [
                quad.full_many(cls.rollout_batch(np.arange(s, s + 1000), pd.policy), dt=cls.fine_dt())
                for s in range(10**7, 10**7 + args.reference, 1000)
            ]
        )
        v, se = returns.mean(), returns.std(ddof=1) / np.sqrt(len(returns))
        print(
            f"full-grid value {v:.4f} ± {se:.4f} (standard error; {len(returns)} trajectories, "
            f"{time.perf_counter() - t0:.0f} s)"
        )
    else:
        v = args.value
    covered = 0
    for k in range(args.runs):
        cmd = [
            sys.executable,
            "-m",
            "mcquad",
            "evaluate",
            "Pendulum-v1",
            "--policy",
            f"{tmp}/pd.py:policy",
            "--budget",
            str(args.budget),
            "--method",
            args.method,
            "--seed",
            str(k * 10**5),
            "--value",
            "integral",  # the full-grid value above is the time integral
            "--interval",
            args.interval,
            "--quiet",
            "--json",
        ]
        if args.method != "auto" or args.param is not None:
            cmd += ["--param", f"{args.param if args.param is not None else PARAMS[args.method]:g}"]
        d = json.loads(
            subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1]
        )
        hit = d["ci_low"] <= v <= d["ci_high"]
        covered += hit
        print(
            f"  seed {k * 10**5:>9,}: {d['value']:.4f} [{d['ci_low']:.4f}, {d['ci_high']:.4f}] "
            f"{'covers' if hit else 'MISSES'}; {d['method']} {d['param']:.4g}, M = {d['n_trajectories']}, "
            f"{d['points_used']:,} points" + (f" (probe {d['probe_points']:,})" if d.get("probe_points") else "")
        )
    print(f"{covered} of {args.runs} intervals ({args.interval}) cover the full-grid value")
    if args.no_counting:
        return

    class Counting:
        n = 0

        def __call__(self, obs, action, next_obs):
            self.n += len(obs)
            th = np.arctan2(obs[:, 1], obs[:, 0])
            return -(th**2 + 0.1 * obs[:, 2] ** 2 + 0.001 * np.clip(action[:, 0], -2, 2) ** 2)

    print(f"\ncounting reward fn at B = {args.budget:,}:")
    for method, p in PARAMS.items():
        fn = Counting()
        r = evaluate("Pendulum-v1", pd.policy, budget=args.budget, method=method, param=p, reward=fn, seed=7)
        print(
            f"  {method:17s} evaluations {fn.n:6,} == points charged {r.points_used:6,} <= B: "
            f"{fn.n == r.points_used <= args.budget}  (M = {r.n_trajectories}, dropped {r.points_dropped})"
        )
    assert {resolve(m)[0].name for m in PARAMS} >= {n for n, m in METHODS.items() if m.per_start is not None}


if __name__ == "__main__":
    main()
