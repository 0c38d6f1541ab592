"""Why ``auto`` leaves tolerance-driven samplers out: a stopping threshold a pilot cannot see.

    MCQUAD_DATA_DIR=data python benchmarks/auto_cliff.py [--env Hopper-smooth] [--pilots 8]

On one env of ``mcquad reproduce compare`` (its data, collected or reused from the data
directory), the paper's adaptive rule with Simpson at tolerances relative to the mean |return|
(the grid ``auto`` once scored): per tolerance, the mean points per trajectory, the mean error
over all starts, how many starts err by more than 1% of the mean |return|, and the chance that
``--pilots`` pilot starts drawn at random (with replacement) include none of them -- the
chance that a pilot sees a harmless candidate where the rewards have a harmful one.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from mcquad import quadrature as quad
from mcquad.experiments.runner import env_data
from mcquad.experiments.spec import load_spec
from mcquad.trajectories import TrajectorySet


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="Hopper-smooth", help="a compare env label")
    ap.add_argument("--pilots", type=int, default=8, help="pilot starts (auto's default 8)")
    args = ap.parse_args(argv)
    env = next((e for e in load_spec("compare").envs if e.label == args.env), None)
    if env is None:
        raise SystemExit(f"--env: no compare env {args.env!r}")
    path = env_data(env, Path(os.environ.get("MCQUAD_DATA_DIR", "data")))
    ts = TrajectorySet.load(path)
    G = quad.full_many(ts, dt=ts.dt)
    scale = float(np.mean(np.abs(G)))
    print(f"{args.env}: {len(ts)} starts x {int(ts.lengths.mean())} samples, mean |return| {scale:.5g}")
    print(f"{'tol / |return|':>15} {'points':>7} {'mean error':>11} {'starts off by >1%':>18} "
          f"{'P(pilot sees none)':>19}")
    for k in range(4, 16, 2):
        rel = 2.0 ** -k
        v, n = quad.adaptive_many(ts, rel * scale, dt=ts.dt, rule="simpson")
        e = v - G
        bad = int(np.sum(np.abs(e) > 0.01 * scale))
        print(f"{rel:>15.3g} {n.mean():>7.1f} {e.mean():>11.4g} {bad:>11} of {len(ts):<4} "
              f"{(1 - bad / len(ts)) ** args.pilots:>19.2f}")


if __name__ == "__main__":
    main()
