"""The compiled samplers of two checkouts of mcquad, timed side by side (alternating runs, one run).

    python benchmarks/revisions.py OTHER_SRC [--starts 200] [--length 50000] [--rounds 3] [--sources]

OTHER_SRC is the ``src`` directory of another checkout (e.g. ``git worktree add /tmp/old HEAD~1``,
then ``/tmp/old/src``); this checkout's ``src`` is the other side.  Each round runs one fresh
process per side, alternating, on the same smooth rewards; a process warms each sampler up once
(compiling or loading it from the cache) and then takes the best of three calls.  Printed: the
median over rounds of each side's best time and their ratio (this / other), and whether the values
agree bitwise.  ``--sources`` adds each sampler against a reward source (``[source]`` rows: a
``CallbackSource`` over the same rewards, computing only the points asked).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"

CHILD = r"""
import json, sys, time
import numpy as np
import mcquad.quadrature as q

S, L, LAZY = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "1"
t = np.arange(L) * 1e-3
rng = np.random.default_rng(0)
ts = [np.sin(2 * np.pi * (0.2 + 0.3 * rng.random()) * t) + 0.1 * t for _ in range(S)]
flat = np.concatenate(ts)
offsets = np.concatenate([[0], np.cumsum([len(r) for r in ts])])


def source():  # a fresh reward source over the same rewards, computing only what is asked
    return q.CallbackSource([len(r) for r in ts], lambda traj, idx: flat[offsets[traj] + idx])


samplers = {
    "uniform h=64": lambda x: q.uniform_many(x, 64, dt=1e-3, gamma=0.99),
    "adaptive tol=1e-4": lambda x: q.adaptive_many(x, 1e-4, dt=1e-3, gamma=0.99),
    "adaptive simpson tol=1e-6": lambda x: q.adaptive_many(x, 1e-6, dt=1e-3, gamma=0.99, rule="simpson"),
    "global max_points=65": lambda x: q.global_adaptive_many(x, max_points=65, dt=1e-3, gamma=0.99),
    "causal tol=1e-4": lambda x: q.causal_many(x, 1e-4, dt=1e-3, gamma=0.99),
    "neighbour max_points=65": lambda x: q.neighbour_many(x, max_points=65, dt=1e-3, gamma=0.99),
}
calls = {}
for name, f in samplers.items():
    calls[name] = lambda f=f: f(ts)
    if LAZY:
        calls[name + " [source]"] = lambda f=f: f(source())
out = {}
for name, call in calls.items():
    values = call()[0]
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    out[name] = {"seconds": min(times), "values": np.asarray(values).tolist()}
print(json.dumps(out))
"""


def run(src: Path, starts: int, length: int, lazy: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(starts), str(length), "1" if lazy else "0"],
                         capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("other", type=Path, help="the src directory of the other checkout")
    p.add_argument("--starts", type=int, default=200)
    p.add_argument("--length", type=int, default=50_000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--sources", action="store_true",
                   help="also time each sampler against a reward source (a CallbackSource over the same rewards)")
    a = p.parse_args(argv)
    if not (a.other / "mcquad" / "__init__.py").is_file():
        p.error(f"{a.other} holds no mcquad package")
    ours, theirs = [], []
    for _ in range(a.rounds):
        ours.append(run(HERE, a.starts, a.length, a.sources))
        theirs.append(run(a.other, a.starts, a.length, a.sources))
    print(f"{a.starts} trajectories x {a.length} steps, median of {a.rounds} rounds (best of 3 calls each)")
    print(f"{'sampler':37s} {'this s':>9s} {'other s':>9s} {'ratio':>7s}  values")
    for name in ours[0]:
        mine = statistics.median(r[name]["seconds"] for r in ours)
        other = statistics.median(r[name]["seconds"] for r in theirs)
        same = ours[0][name]["values"] == theirs[0][name]["values"]
        print(f"{name:37s} {mine:9.4f} {other:9.4f} {mine / other:7.2f}  {'identical' if same else 'DIFFER'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
