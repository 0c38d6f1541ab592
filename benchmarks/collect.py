"""Collection throughput with the policy in the loop against physics-only ``mujoco.rollout``.

For each MuJoCo env, side by side in one run, over the same reset states:

- ``rollout``: physics only, one ``mujoco.rollout.Rollout`` call stepping every
  start with zero controls for all steps (``nthread`` = usable cores);
- ``batch``: physics only through the ``mujoco.batch.Batch`` loop that
  collection uses, one call per fine step, constant controls, no policy;
- ``collect``: ``Env.rollout_batch`` with the shipped ``dau/ENV`` policy (a
  2x128 float32 MLP of Linear, LayerNorm, ReLU blocks and a tanh output,
  evaluated by :class:`mcquad.policies.mlp.MLPPolicy`) on the batch every fine
  step, rewards computed, only rewards kept.  ``--width W`` uses a random
  2xW MLP of the same form instead (e.g. 256, a heavier policy);
- ``whole``: the same with the policy's matrix products taken over the whole
  batch at once (``MLPPolicy(rows=None)``, batch-variant) instead of the
  batch-invariant fixed-size blocks ``collect`` uses; ``inv`` = collect / whole,
  the throughput cost of batch invariance.  On a loaded machine the wall
  rates are noisy; the first table isolates the policy: CPU microseconds per
  forward of the shipped policy on one BLAS thread (as in collection) at 1,
  10 and 250 rows (a lane of a 500-start chunk), blocked vs whole-batch.

Hopper and Ant run with ``terminate_when_unhealthy=False`` so that falls do
not shrink the batch and both sides step the same number of simulations.  Then the
peak RSS of ``mcquad.collect.collect`` in fresh processes at two horizons,
extrapolated linearly to 1,000 starts x 50,000 steps.

    python benchmarks/collect.py [--starts 500] [--steps 400] [--repeat 3] [--envs Hopper Ant ...]
    python benchmarks/collect.py --forward-only   # the policy-forward table alone
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import mujoco
import mujoco.batch
import mujoco.rollout
import numpy as np

from mcquad.policies.mlp import ROWS, MLPPolicy, load_npz

NAMES = ["InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant"]
NO_TERMINATION = {"Hopper": {"terminate_when_unhealthy": False}, "Ant": {"terminate_when_unhealthy": False}}


class _Clock:
    """Wall and process CPU time since creation."""

    def __init__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def rates(self, n_steps):
        """(steps per wall second, steps per CPU second of all threads)."""
        return n_steps / (time.perf_counter() - self.wall), n_steps / (time.process_time() - self.cpu)


def start_states(env, seeds, spec):
    out = np.empty((len(seeds), mujoco.mj_stateSize(env.model, spec)))
    for i, s in enumerate(seeds):
        env.reset(seed=int(s))
        mujoco.mj_getState(env.model, env.data, out[i], spec)
    return out


def physics_rollout(env, seeds, steps, nthread):
    """Steps/s of one open-loop mujoco.rollout call, zero controls."""
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    x0 = start_states(env, seeds, full)
    control = np.zeros((len(seeds), steps, env.model.nu))
    state = np.empty((len(seeds), steps, x0.shape[1]))
    sensordata = np.empty((len(seeds), steps, env.model.nsensordata))
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        datas = [mujoco.MjData(env.model) for _ in range(max(nthread, 1))]
        clock = _Clock()
        pool.rollout([env.model] * len(seeds), datas, x0, control, state=state, sensordata=sensordata,
                     nstep=steps, skip_checks=True)
    return clock.rates(len(seeds) * steps)


def physics_batch(env, seeds, steps, nthread):
    """Steps/s of the per-fine-step Batch loop, constant controls, no policy."""
    b = mujoco.batch.Batch(env.model, nsim=len(seeds), nthread=nthread)
    b.state[:] = start_states(env, seeds, int(mujoco.mjtState.mjSTATE_INTEGRATION))
    clock = _Clock()
    for _ in range(steps):
        b.step()
    return clock.rates(len(seeds) * steps)


def make_policy(name, env, width=None, rows=ROWS):
    """The shipped ``dau/<name>`` policy, or a random 2 x ``width`` MLP; ``rows`` as MLPPolicy's."""
    if width is None:
        from mcquad.policies import WEIGHTS_DIR

        return load_npz(WEIGHTS_DIR / f"{name}.npz", name=f"dau/{name}", rows=rows)
    return MLPPolicy.random(env.observation_space.shape[0], env.action_space.shape[0], width=width, rows=rows)


def forward_cpu_us(policy, n, calls=200, rounds=5):
    """Best-of-rounds CPU microseconds of one ``policy`` call on ``n`` rows, one BLAS thread."""
    from threadpoolctl import threadpool_limits

    obs = np.random.default_rng(0).normal(size=(n, policy.obs_dim))
    best = np.inf
    with threadpool_limits(1, user_api="blas"):
        for _ in range(rounds):
            t = time.process_time()
            for _ in range(calls):
                policy(obs)
            best = min(best, (time.process_time() - t) / calls * 1e6)
    return best


def forward_table(names, width=None, sizes=(1, 10, 250)):
    print("policy forward, CPU us per call (one BLAS thread, best of 5 x 200): "
          "blocked (collect) / whole-batch")
    print(f"{'env':<24}" + "".join(f"{f'{n} rows':>18}" for n in sizes))
    for name in names:
        env = env_cls(name)(**NO_TERMINATION.get(name, {}))
        cells = [f"{forward_cpu_us(make_policy(name, env, width), n):.0f} / "
                 f"{forward_cpu_us(make_policy(name, env, width, rows=None), n):.0f}" for n in sizes]
        print(f"{name:<24}" + "".join(f"{c:>18}" for c in cells), flush=True)


def env_cls(name):
    from mcquad.envs import env_class

    return env_class(f"mcquad/{name}-v0")


def collection(cls, name, seeds, steps, kwargs, nthread, width=None, rows=ROWS):
    env = cls(**kwargs)
    policy = make_policy(name, env, width, rows)
    clock = _Clock()
    out = cls.rollout_batch(seeds, policy, horizon=steps, nthread=nthread, **kwargs)
    return clock.rates(sum(len(r) for r in out))


def _rss_mb(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    raise KeyError(field)


def rss_child(name, starts, steps):
    """Run one collect() and print its peak RSS in MB (called in a fresh process)."""
    from mcquad.collect import collect
    from mcquad.envs import env_class

    cls = env_class(f"mcquad/{name}-v0")
    kwargs = NO_TERMINATION.get(name, {})
    env = cls(**kwargs)
    policy = make_policy(name, env)
    before = _rss_mb("VmRSS")
    try:  # reset the high-water mark, so that the import's transient peak does not hide the collection's
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        field = "VmHWM"
    except OSError:
        field = None
    ts = collect(f"mcquad/{name}-v0", policy, starts, horizon=steps, env_kwargs=kwargs, engine="serial",
                 progress=False)
    peak = _rss_mb(field) if field else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"before_mb": before, "peak_mb": peak, "n_rewards": int(len(ts.rewards))}))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--starts", type=int, default=500, help="starts per env (one batch)")
    p.add_argument("--steps", type=int, default=400, help="fine steps per start")
    p.add_argument("--envs", nargs="+", default=NAMES, choices=NAMES)
    p.add_argument("--repeat", type=int, default=3, help="rounds per env (medians are printed)")
    p.add_argument("--threads", type=int, default=None, help="default: usable cores")
    p.add_argument("--width", type=int, default=None,
                   help="a random 2 x WIDTH MLP policy instead of the shipped dau/ENV one")
    p.add_argument("--rss-env", default="Ant", help="env of the peak-RSS measurement ('' to skip)")
    p.add_argument("--rss-starts", type=int, default=1000)
    p.add_argument("--rss-steps", type=int, nargs=2, default=[300, 1200])
    p.add_argument("--forward-only", action="store_true", help="only the policy-forward table")
    p.add_argument("--rss-child", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.rss_child:
        return rss_child(args.rss_child[0], int(args.rss_child[1]), int(args.rss_child[2]))

    from mcquad.engines import default_jobs
    from mcquad.envs import env_class

    nthread = args.threads or default_jobs()
    forward_table(args.envs, args.width)
    if args.forward_only:
        return
    seeds = np.arange(args.starts)
    what = "the shipped dau/ENV policy" if args.width is None else f"a random 2x{args.width} MLP"
    print(f"policy: {what}; {args.starts} starts x {args.steps} fine steps, {nthread} threads, "
          f"median of {args.repeat} rounds; "
          f"steps/s (wall); ratio = collect / rollout, wall; cpu = the same ratio per CPU-second;\n"
          f"whole = collect with batch-variant whole-batch products; inv = collect / whole, wall;\n"
          f"1000x50k = estimated wall time of 1,000 starts x the env's horizon; load = 1-min load average")
    print(f"{'env':<24}{'rollout':>10}{'batch':>10}{'collect':>10}{'whole':>10}{'ratio':>8}{'cpu':>8}"
          f"{'inv':>7}{'1000x50k':>12}{'load':>7}")
    for name in args.envs:
        cls = env_class(f"mcquad/{name}-v0")
        kwargs = NO_TERMINATION.get(name, {})
        env = cls(**kwargs)
        # The machine is shared: measure in back-to-back rounds and take medians,
        # the ratios per round, so that load changes hit both sides alike.
        # CPU rates (steps per CPU-second) are insensitive to other processes' load.
        rounds = np.array([(physics_rollout(env, seeds, args.steps, nthread),
                            physics_batch(env, seeds, args.steps, nthread),
                            collection(cls, name, seeds, args.steps, kwargs, nthread, args.width),
                            collection(cls, name, seeds, args.steps, kwargs, nthread, args.width, rows=None))
                           for _ in range(args.repeat)])
        phys, batch, coll, whole = np.median(rounds[:, :, 0], axis=0)
        ratio = np.median(rounds[:, 2, 0] / rounds[:, 0, 0])
        cpu_ratio = np.median(rounds[:, 2, 1] / rounds[:, 0, 1])
        inv = np.median(rounds[:, 2, 0] / rounds[:, 3, 0])
        full = 1000 * cls.horizon / coll / 60
        print(f"{name:<24}{phys:>10.0f}{batch:>10.0f}{coll:>10.0f}{whole:>10.0f}{ratio:>8.2f}{cpu_ratio:>8.2f}"
              f"{inv:>7.2f}{full:>8.0f} min{os.getloadavg()[0]:>7.1f}", flush=True)
    if args.rss_env:
        peaks = []
        for steps in args.rss_steps:
            res = subprocess.run([sys.executable, __file__, "--rss-child", args.rss_env, str(args.rss_starts),
                                  str(steps)], capture_output=True, text=True, check=True)
            peaks.append(json.loads(res.stdout.strip().splitlines()[-1]))
        (t1, t2), (a, b) = args.rss_steps, peaks
        slope = (b["peak_mb"] - a["peak_mb"]) / (t2 - t1)
        horizon = env_class(f"mcquad/{args.rss_env}-v0").horizon
        est = b["peak_mb"] + slope * (horizon - t2)
        print(f"peak RSS of collect({args.rss_env}, {args.rss_starts} starts): "
              f"{t1} steps {a['peak_mb']:.0f} MB, "
              f"{t2} steps {b['peak_mb']:.0f} MB (import {b['before_mb']:.0f} MB); "
              f"linear extrapolation to {horizon} steps: {est:.0f} MB")


if __name__ == "__main__":
    main()
