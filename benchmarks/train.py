"""DAU training throughput: env steps/s and gradient updates/s, measured side by side.

For each task, times (a) stepping the batch of ``--n-envs`` training envs with
actor inference (no learning) and (b) gradient updates alone, each on one
thread, and prints the resulting steps/s, updates/s and the throughput of the
full loop at ``--utd`` updates per transition.

    python benchmarks/train.py                 # all five tasks
    python benchmarks/train.py Hopper --seconds 5
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch

from mcquad.dau.trainer import Config, Trainer


def measure(env, n_envs, seconds, batch, utd, hidden):
    with tempfile.TemporaryDirectory() as d:
        tr = Trainer(Config(env=env, n_envs=n_envs, batch=batch, hidden=hidden, warmup=0, steps=10**9),
                     d, quiet=True)
        obs, steps, t0 = tr.envs.obs.copy(), 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            a = tr._explore(obs)
            s2, r, te, tr_, obs = tr.envs.step(a)
            tr.buffer.add(obs, a, r, te, s2)
            tr.norm.update(s2)
            steps += n_envs
        sps = steps / (time.perf_counter() - t0)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            tr.update()
            n += 1
        ups = n / (time.perf_counter() - t0)
    loop = 1.0 / (1.0 / sps + utd / ups)  # transitions/s of the full loop
    return sps, ups, loop, tr.dt


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("envs", nargs="*", default=["InvertedDoublePendulum", "Swimmer", "Hopper",
                                                 "HalfCheetah", "Ant"])
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--hidden", type=int, default=None)
    p.add_argument("--utd", type=float, default=0.5)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    print(f"{'task':<24} {'dt':>6} {'env steps/s':>12} {'updates/s':>10} {'loop steps/s':>13} "
          f"{'sim s per wall s':>17}")
    for env in a.envs:
        sps, ups, loop, dt = measure(env, a.n_envs, a.seconds, a.batch, a.utd, a.hidden)
        print(f"{env:<24} {dt:>6.3f} {sps:>12.0f} {ups:>10.0f} {loop:>13.0f} {loop * dt:>17.1f}", flush=True)


if __name__ == "__main__":
    main()
