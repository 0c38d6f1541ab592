"""Shipped DAU policies in the paper's setting: the policy table.

frame_skip=1, model timestep 0.001 s, the policy evaluated at every 1 ms step,
horizon 50 s (Swimmer 40 s), starts ``env.reset(seed=s)`` for s = 0..N-1.
Prints per policy: runs without termination, forward velocity (mean, std and
5-95 % range over runs, each run's mean until it ends), mean seconds survived
and the return in the paper's units (sum of per-1-ms-step v5 rewards); for
Pusher also the runs whose object ends within 0.05 m of the goal.  The runs are
collection's own episodes (``mcquad.dau.evaluate`` on ``mcquad.envs.mujoco``).

    python benchmarks/policies.py                       # all dau/* policies, 100 starts
    python benchmarks/policies.py dau/Hopper --seeds 5  # quick check
    python benchmarks/policies.py --npz path.npz        # an exported file not shipped yet
    python benchmarks/policies.py --pt runs/Ant/snapshots/*.pt --seeds 20  # rank a run's checkpoints (torch)
    python benchmarks/policies.py --pt runs/Pusher-sac/snapshots/*.zip --seeds 20  # a train-sac run's
"""

from __future__ import annotations

import os

# a batch of ~100 rows is far too small for threaded BLAS; threads only contend
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

from mcquad.dau.evaluate import run_policy, table_row  # noqa: E402
from mcquad.policies import available, load  # noqa: E402
from mcquad.policies.mlp import load_npz  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="policy names (default: every dau/* policy)")
    p.add_argument("--npz", nargs="*", default=[], help="exported .npz files to evaluate too")
    p.add_argument("--pt", nargs="*", default=[],
                   help="DAU (.pt) or SAC (.zip) checkpoints, e.g. a run's snapshots/, to export and evaluate; "
                   "needs torch (and stable-baselines3 for .zip)")
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--horizon", type=float, default=None, help="seconds (default 50; Swimmer 40)")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    names = a.names or ([] if a.npz or a.pt else [n for n in available() if n.startswith("dau/")])
    policies = [load(n) for n in names] + [load_npz(f, name=f) for f in a.npz] + [_from_pt(f) for f in a.pt]
    rows = []
    head = (f"{'policy':<28} {'runs':>4} {'no term':>7} {'v mean':>8} {'v std':>7} "
            f"{'v 5-95%':>15} {'secs':>6} {'return':>11} {'ret std':>9} {'wall':>6}")
    print(head)
    for pol in policies:
        t0 = time.perf_counter()
        row = table_row(pol.name, run_policy(pol, range(a.seeds), a.horizon, progress=a.progress))
        row["wall_seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(f"{row['policy']:<28} {row['runs']:>4} {row['no_termination']:>7} {row['v_mean']:>8.3f} "
              f"{row['v_std']:>7.3f} {row['v_p5']:>7.3f}..{row['v_p95']:<6.3f} {row['mean_seconds']:>6.1f} "
              f"{row['return_mean']:>11.0f} {row['return_std']:>9.0f} {row['wall_seconds']:>5.0f}s"
              + (f"  {row['within_0.05m']}/{row['runs']} within 0.05 m (mean {row['distance_mean']:.3f} m)"
                 if "within_0.05m" in row else ""), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return rows


def _from_pt(path):
    """The actor of a DAU or SAC checkpoint, exported to a temporary .npz and loaded as collection loads it."""
    import tempfile

    if str(path).endswith(".zip"):
        from mcquad.dau.sac import export_npz
    else:
        from mcquad.dau.trainer import export_npz

    with tempfile.TemporaryDirectory() as d:
        return load_npz(export_npz(path, "dau/checkpoint", f"{d}/policy.npz"), name=str(path))


if __name__ == "__main__":
    main()
