"""DAU training throughput: env steps/s and gradient updates/s, measured side by side.

For each task, times (a) stepping the ``--n-envs`` training envs (Gymnasium's
vector API) with actor inference (no learning) and (b) gradient updates alone,
each on one thread, and prints the resulting steps/s, updates/s and the
throughput of the full loop at ``--utd`` updates per transition, per wall
second and per CPU second of the thread (the second is what an idle core would
give when the machine is busy).

    python benchmarks/train.py                 # all six tasks
    python benchmarks/train.py Hopper --seconds 5
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from mcquad.dau.trainer import Config, Trainer


def measure(env, n_envs, seconds, batch, utd, hidden):
    """Per wall second and per CPU second of this thread: (env steps, updates, loop steps), dt."""
    with tempfile.TemporaryDirectory() as d:
        tr = Trainer(Config(env=env, n_envs=n_envs, batch=batch, hidden=hidden, warmup=0, steps=10**9),
                     d, quiet=True)
        obs, steps = tr.envs.obs, 0
        w0, c0 = time.perf_counter(), time.thread_time()
        while time.perf_counter() - w0 < seconds:
            a = tr._explore(obs)
            s2, r, te, tr_, nxt = tr.envs.step(a)
            tr.buffer.add(obs, a, r, te, s2)
            tr.norm.update(s2)
            obs = nxt
            steps += n_envs
        sps = np.array([steps / (time.perf_counter() - w0), steps / (time.thread_time() - c0)])
        n, w0, c0 = 0, time.perf_counter(), time.thread_time()
        while time.perf_counter() - w0 < seconds:
            tr.update()
            n += 1
        ups = np.array([n / (time.perf_counter() - w0), n / (time.thread_time() - c0)])
    loop = 1.0 / (1.0 / sps + utd / ups)  # transitions/s of the full loop
    return sps, ups, loop, tr.dt


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("envs", nargs="*", default=["InvertedDoublePendulum", "Swimmer", "Hopper",
                                                 "HalfCheetah", "Ant", "Pusher"])
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--hidden", type=int, default=None)
    p.add_argument("--utd", type=float, default=0.5)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    print("per wall second (per CPU second of the thread: what an idle core would give)")
    print(f"{'task':<24} {'dt':>6} {'env steps/s':>14} {'updates/s':>12} {'loop steps/s':>14} "
          f"{'sim s per wall s':>17}")
    for env in a.envs:
        sps, ups, loop, dt = measure(env, a.n_envs, a.seconds, a.batch, a.utd, a.hidden)
        pair = [f"{x[0]:.0f} ({x[1]:.0f})" for x in (sps, ups, loop)]
        print(f"{env:<24} {dt:>6.3f} {pair[0]:>14} {pair[1]:>12} {pair[2]:>14} {loop[0] * dt:>17.1f}",
              flush=True)


if __name__ == "__main__":
    main()
