"""`mcquad.evaluate` with every step observed vs a plain Gymnasium loop over the same trajectories.

Both simulate the episodes from ``reset(seed=s)`` for the same seeds with the same NumPy policy: the
loop one Env, one step and one policy call at a time (what a user writes); evaluate through its
Gymnasium adapter (Envs built once and reused, the policy called on the batch of running episodes),
observing every step (``uniform``, h = 1, budget = the loop's steps).  Rounds alternate the two; the
script prints each subject's best wall and CPU time (``time.process_time``, steadier on a busy
machine), the speed ratios (loop time / evaluate time: above 1, evaluate is faster) and checks that
both give the same returns (to a relative 1e-6).

    python benchmarks/evaluate_speed.py [--envs InvertedPendulum-v5 Pendulum-v1] [--trajectories 60] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium
import numpy as np

import mcquad
from mcquad.testing.reference import plain_returns

# Linear state feedback: stabilises the pole of InvertedPendulum-v5, swings Pendulum-v1.
GAINS = {"InvertedPendulum-v5": np.array([[1.0, 8.0, 0.8, 1.2]]), "Pendulum-v1": np.array([[0.0, -8.0, -2.0]])}


def make_policy(env_id):
    k = GAINS[env_id]

    def policy(obs, t=None):  # (n, obs_dim) -> (n, 1)
        return np.clip(np.asarray(obs, np.float64) @ k.T, -2.0, 2.0)

    return policy


def plain_loop(env_id, policy, seeds):
    env = gymnasium.make(env_id)
    try:
        return plain_returns(env, lambda o: policy(o[None])[0], seeds)
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", nargs="*", default=list(GAINS))
    ap.add_argument("--trajectories", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; best of {args.rounds} rounds")
    print(f"{'env':22s} {'traj':>5s} {'steps':>7s} {'loop s':>8s} {'evaluate s':>11s} {'speed ratio':>12s} "
          f"{'loop cpu':>9s} {'eval cpu':>9s} {'cpu ratio':>10s}  same returns")
    seeds = np.arange(args.trajectories)
    for env_id in args.envs:
        policy = make_policy(env_id)
        want, steps = plain_loop(env_id, policy, seeds)  # warm-up, and the budget
        mcquad.evaluate(env_id, policy, budget=steps, method="uniform", param=1, seed=0)  # warm-up (compiled kernels)
        t_loop, t_eval = [], []  # (wall, cpu) of each round
        for _ in range(args.rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            plain_loop(env_id, policy, seeds)
            t_loop.append((time.perf_counter() - t0, time.process_time() - c0))
            t0, c0 = time.perf_counter(), time.process_time()
            res = mcquad.evaluate(env_id, policy, budget=steps, method="uniform", param=1, seed=0)
            t_eval.append((time.perf_counter() - t0, time.process_time() - c0))
        # to 1e-6: the policy's products on a batch and on one row may differ in their last bits
        same = res.n_trajectories == len(seeds) and np.allclose(res.estimates, want, rtol=1e-6, atol=1e-9)
        (lo, lc), (ev, ec) = (np.min(t, axis=0) for t in (t_loop, t_eval))
        print(f"{env_id:22s} {len(seeds):5d} {steps:7,d} {lo:8.3f} {ev:11.3f} {lo / ev:11.2f}x "
              f"{lc:9.3f} {ec:9.3f} {lc / ec:9.2f}x  {same}")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
