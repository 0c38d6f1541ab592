"""Peak memory of the largest collection, measured and extrapolated.

The largest collection of the paper is 10,000 starts x 50,000 fine steps of a
MuJoCo env (Ant: float32 rewards, 2.0 GB).  That is hours here, so this runs
``mcquad.collect.collect(..., out=DIR)`` (chunked, resumable: the path a
large run takes) on mcquad/Ant-v0 in fresh processes at a few horizons, and
prints side by side, for each size: the peak RSS above the process's baseline
after imports, the size of the rewards it keeps, and their ratio.  A linear
fit of that growth in the rewards of the whole set and in those of one chunk
(simulated at a time) extrapolates to the full size.

Ant runs with ``terminate_when_unhealthy=False`` and zero actions, so every
trajectory runs the whole horizon (the worst case for memory).

    python benchmarks/memory.py [--runs 200x3000 400x3000 200x9000] [--chunk 100] [--env Ant]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile

import numpy as np

FULL_STARTS, FULL_STEPS = 10_000, 50_000


def _zero_policy(act_dim: int):
    def policy(obs, t=None):
        return np.zeros((len(obs), act_dim), np.float32)

    return policy


def child(env: str, starts: int, steps: int, chunk: int) -> None:
    """One collect() to disk in this (fresh) process; prints its memory in MB as JSON.

    Peak RSS is what the machine must have; the tracemalloc peak (every NumPy
    buffer, not MuJoCo's own fixed buffers) is exact, so it is what is fitted.
    """
    import tracemalloc

    from mcquad.collect import collect
    from mcquad.envs import env_class

    env_id = f"mcquad/{env}-v0"
    kw = {"terminate_when_unhealthy": False} if env in ("Ant", "Hopper") else {}
    act_dim = env_class(env_id)(**kw).action_space.shape[0]
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with tempfile.TemporaryDirectory() as tmp:
        tracemalloc.start()
        ts = collect(env_id, _zero_policy(act_dim), starts, horizon=steps, env_kwargs=kw, out=f"{tmp}/set",
                     engine="serial", chunk_size=chunk, progress=False)
        heap = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        n, nbytes = int(len(ts.rewards)), int(ts.rewards.nbytes)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"base_mb": base, "peak_mb": peak, "heap_mb": heap, "n_rewards": n,
                      "rewards_mb": nbytes / 2**20}))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Ant")
    p.add_argument("--runs", nargs="+", default=["200x3000", "400x3000", "200x9000"],
                   help="STARTSxSTEPS sizes; at least three, varying both (default 200x300 400x300 200x900)")
    p.add_argument("--chunk", type=int, default=100, help="chunk size of the measured runs (more chunks, cheaply); "
                   "the extrapolation uses the env's own")
    p.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(args.child[0], int(args.child[1]), int(args.child[2]), int(args.chunk))
        return 0
    from mcquad.envs import env_class

    try:
        cls = env_class(f"mcquad/{args.env}-v0")
    except (ImportError, AttributeError, ValueError) as e:
        print(f"mcquad/{args.env}-v0 is not available ({e}); nothing measured")
        return 1
    chunk, full_chunk = args.chunk, cls.default_chunk_size
    sizes = [tuple(int(x) for x in r.split("x")) for r in args.runs]
    rows = []
    for starts, steps in sizes:
        r = subprocess.run([sys.executable, __file__, "--child", args.env, str(starts), str(steps),
                            "--chunk", str(chunk)],
                           capture_output=True, text=True, check=True)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    print(f"collect(mcquad/{args.env}-v0, out=DIR), chunks of {chunk} starts, full-length trajectories, "
          f"fresh processes")
    print(f"{'starts':>7} {'steps':>6} {'rewards MB':>11} {'peak RSS MB':>12} {'RSS growth':>11} "
          f"{'heap peak MB':>13} {'heap/rewards':>13}")
    for (starts, steps), r in zip(sizes, rows):
        g = r["peak_mb"] - r["base_mb"]
        print(f"{starts:>7} {steps:>6} {r['rewards_mb']:11.2f} {r['peak_mb']:12.0f} {g:11.0f} "
              f"{r['heap_mb']:13.2f} {r['heap_mb'] / r['rewards_mb']:12.2f}x")
    # growth = fixed + per_chunk_value * (chunk rows x steps) + per_set_value * (starts x steps)
    X = np.array([[1.0, min(chunk, st) * sp, st * sp] for st, sp in sizes])
    y = np.array([r["heap_mb"] for r in rows]) * 2**20
    (fixed, per_chunk, per_set), *_ = np.linalg.lstsq(X, y, rcond=None)
    bytes_per = rows[-1]["rewards_mb"] * 2**20 / rows[-1]["n_rewards"]
    full_n = FULL_STARTS * FULL_STEPS
    est = fixed + per_chunk * full_chunk * FULL_STEPS + per_set * full_n
    print(f"heap fit: {per_set:.1f} bytes per reward of the set ({bytes_per:.0f} stored), {per_chunk:.1f} bytes per "
          f"reward of the chunk being simulated, {fixed / 2**20:.1f} MB fixed")
    print(f"extrapolated to {FULL_STARTS:,} starts x {FULL_STEPS:,} steps (chunks of {full_chunk}): rewards "
          f"{full_n * bytes_per / 2**30:.2f} GB, peak heap about {est / 2**30:.1f} GB "
          f"({est / (full_n * bytes_per):.2f}x the rewards), plus the {rows[0]['base_mb']:.0f} MB baseline")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
