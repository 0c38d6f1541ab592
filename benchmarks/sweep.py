"""Sweep wall time at 1 vs 2 workers (and other engines), measured side by side in one run.

The data are collected once into a shared data directory first, so every
timed run does the same work: load the sets, compute the true values and run
every (env, method, parameter) job into a fresh output directory.  Runs of the
engines alternate, ``--repeat`` times, and the median is reported with the
ratio to the 1-worker serial run; results are checked to be identical.  The
first run is shown apart: it includes starting the workers.

    python benchmarks/sweep.py [figure1] [--quick] [--n-starts S] [--repeat 3]
                               [--engines serial:1 joblib:2 dask:2 ray:2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd

from mcquad.experiments.runner import run_sweep
from mcquad.experiments.spec import load_spec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec", nargs="?", default="figure1",
                   help="shipped spec name or TOML path (default figure1)")
    p.add_argument("--quick", action="store_true", help="the spec's quick version")
    p.add_argument("--n-starts", type=int, default=None, help="start states per env (default: the spec's); "
                   "more makes each job heavier")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--engines", nargs="+", default=["serial:1", "joblib:2"],
                   help="ENGINE:WORKERS pairs; the first is the baseline (default serial:1 joblib:2)")
    args = p.parse_args(argv)
    spec = load_spec(args.spec, quick=args.quick)
    if args.n_starts:
        spec = spec.with_n_starts(args.n_starts)
    engines = [(e.split(":")[0], int(e.split(":")[1])) for e in args.engines]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = tmp / "data"
        t0 = time.perf_counter()
        reference = run_sweep(spec, tmp / "warm", data_dir=data, engine="serial", progress=False)
        print(f"spec {spec.name}{' --quick' if args.quick else ''}, {spec.envs[0].n_starts} starts per env: "
              f"{len(reference):,} result rows; "
              f"data collected once in {time.perf_counter() - t0:.1f} s (not timed below)")
        walls = {e: [] for e in engines}
        jobs = {e: [] for e in engines}
        for r in range(args.repeat):
            for engine, n in engines:
                out = tmp / f"{engine}-{n}-{r}"
                t0 = time.perf_counter()
                df = run_sweep(spec, out, data_dir=data, engine=engine, n_jobs=n, progress=False)
                walls[(engine, n)].append(time.perf_counter() - t0)
                jobs[(engine, n)].append(json.loads((out / "manifest.json").read_text())["seconds"]["sweep"])
                pd.testing.assert_frame_equal(df, reference, check_exact=True)  # identical on every engine
    # The first run of a pool engine also starts its workers (imports, compiled kernels loaded);
    # later runs reuse them (joblib keeps its pool; Dask/Ray start a cluster every run).
    later = {e: statistics.median(w[1:]) if len(w) > 1 else w[0] for e, w in walls.items()}
    base = later[engines[0]]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {args.repeat} runs each, "
          "alternating")
    print(f"{'engine':>8} {'workers':>7} {'1st wall s':>10} {'later wall s':>12} {'jobs s':>7} "
          f"{'speed-up':>9}")
    for e in engines:
        jobs_s = statistics.median(jobs[e][1:] or jobs[e])
        print(f"{e[0]:>8} {e[1]:>7} {walls[e][0]:10.2f} {later[e]:12.2f} {jobs_s:7.2f} "
              f"{base / later[e]:8.2f}x")
    print("results identical across engines: yes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
