"""Collection throughput with the policy in the loop against physics-only ``mujoco.rollout``.

For each MuJoCo env, side by side in one run, over the same reset states:

- ``rollout``: physics only, one ``mujoco.rollout.Rollout`` call stepping every
  start with zero controls for all steps (``nthread`` = usable cores);
- ``batch``: physics only through the ``mujoco.batch.Batch`` loop that
  collection uses, one call per fine step, constant controls, no policy;
- ``collect``: ``Env.rollout_batch`` with the shipped ``dau/ENV`` policy (a
  2x128 float32 MLP of Linear, LayerNorm, ReLU blocks and a tanh output,
  evaluated by :class:`mcquad.policies.mlp.MLPPolicy` with its default,
  batch-invariant compiled forward pass) on the batch every fine step, rewards
  computed, only rewards kept.  ``--width W`` uses a random 2xW MLP of the same
  form instead (e.g. 256, a heavier policy);
- ``rows``: the same with one BLAS product per row (``forward="rows"``, batch
  invariant, the forward pass before the compiled one);
- ``whole``: the same with one BLAS product over the whole batch
  (``forward="whole"``, batch-variant); ``c/w`` and ``r/w`` = CPU seconds of
  ``collect`` and ``rows`` / CPU seconds of ``whole``, the CPU cost of batch invariance.

The first table isolates the policy: CPU microseconds per forward of the policy
on one BLAS thread (as in collection) at 1, 10 and 250 rows (a lane of a
500-start chunk) for the three forward passes, measured in interleaved rounds
(each round times every pass in turn, so load changes hit all alike; CPU time
does not count other processes' time, but a shared core's caches still make it
noisy), with the per-round ratio compiled / whole as median [min-max] over the
rounds.  ``--compile-time`` measures the compiled forward pass's first call in
two fresh processes sharing an empty Numba cache: the first compiles, the second
loads the cache.  ``--accuracy`` prints each float32 pass's largest error against
the float64 pass, and how far the rewards of real trajectories (5 starts x 5,000
fine steps) move when collected with the compiled pass instead of one-row products.

Hopper and Ant run with ``terminate_when_unhealthy=False`` so that falls do
not shrink the batch and both sides step the same number of simulations.  Then the
peak RSS of ``mcquad.collect.collect`` in fresh processes at two horizons,
extrapolated linearly to 1,000 starts x 50,000 steps.

    python benchmarks/collect.py [--starts 500] [--steps 400] [--repeat 3] [--envs Hopper Ant ...]
    python benchmarks/collect.py --forward-only [--rounds 7]  # the policy-forward table alone
    python benchmarks/collect.py --compile-time               # first-call compile and cache-load times
    python benchmarks/collect.py --accuracy                   # float32 error, rewards vs one-row products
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

from mcquad.policies.mlp import FORWARDS, MLPPolicy, load_npz

NAMES = ["InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant", "Pusher"]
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


def make_policy(name, env, width=None, forward=FORWARDS[0]):
    """The shipped ``dau/<name>`` policy, or a random 2 x ``width`` MLP; ``forward`` as MLPPolicy's."""
    if width is None:
        from mcquad.policies import WEIGHTS_DIR

        return load_npz(WEIGHTS_DIR / f"{name}.npz", name=f"dau/{name}", forward=forward)
    return MLPPolicy.random(env.observation_space.shape[0], env.action_space.shape[0], width=width,
                            forward=forward)


PASSES = ("rows", "whole", "compiled")  # the forward table's columns


def forward_cpu_us(policies, n, calls=200, rounds=7):
    """CPU microseconds of one call on ``n`` rows, one BLAS thread: (rounds, len(policies)),
    each round timing every policy in turn (``calls`` calls each, after one untimed call)."""
    from threadpoolctl import threadpool_limits

    obs = np.random.default_rng(0).normal(size=(n, policies[0].obs_dim))
    out = np.empty((rounds, len(policies)))
    with threadpool_limits(1, user_api="blas"):
        for p in policies:
            p(obs)
        for r in range(rounds):
            for i, p in enumerate(policies):
                t = time.process_time()
                for _ in range(calls):
                    p(obs)
                out[r, i] = (time.process_time() - t) / calls * 1e6
    return out


def forward_table(names, width=None, sizes=(1, 10, 250), rounds=7, calls=200):
    print(f"policy forward, CPU us per call on a batch of n rows (one BLAS thread; median of {rounds} "
          f"interleaved rounds x {calls} calls): one-row = one BLAS product per row, whole = one BLAS "
          f"product for the batch (batch-variant), compiled = the default kernel; c/w = compiled / whole "
          f"per round, median [min-max]; o/w = one-row / whole, median; load = 1-min load average")
    print(f"{'env':<24}{'n':>5}{'one-row':>9}{'whole':>8}{'compiled':>10}{'c/w':>7}{'[min-max]':>13}"
          f"{'o/w':>7}{'load':>7}")
    for name in names:
        env = env_cls(name)(**NO_TERMINATION.get(name, {}))
        policies = [make_policy(name, env, width, forward=f) for f in PASSES]
        for n in sizes:
            t = forward_cpu_us(policies, n, calls, rounds)
            rows, whole, comp = np.median(t, axis=0)
            cw = t[:, 2] / t[:, 1]
            print(f"{name:<24}{n:>5}{rows:>9.0f}{whole:>8.0f}{comp:>10.0f}{np.median(cw):>7.2f}"
                  f"{f'[{cw.min():.2f}-{cw.max():.2f}]':>13}{np.median(t[:, 0] / t[:, 1]):>7.2f}"
                  f"{os.getloadavg()[0]:>7.1f}", flush=True)


_FIRST_CALL = """
import json, time
import numpy as np
from mcquad.policies.mlp import MLPPolicy, _forward
p = MLPPolicy.random(27, 8)
obs = np.zeros((3, 27))
c, w = time.process_time(), time.perf_counter()
p(obs)
c, w = time.process_time() - c, time.perf_counter() - w
print(json.dumps({"cpu": c, "wall": w, "hits": sum(_forward.stats.cache_hits.values()),
                  "misses": sum(_forward.stats.cache_misses.values())}))
"""


def compile_time():
    """First call of the compiled forward pass in two fresh processes sharing an empty cache."""
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for what in ("compile (empty cache)", "load (cached)"):
            res = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True,
                                 check=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            print(f"compiled forward, first call in a new process, {what}: {r['cpu']:.2f} s CPU, "
                  f"{r['wall']:.2f} s wall (cache hits {r['hits']}, misses {r['misses']}; "
                  f"load {os.getloadavg()[0]:.1f})", flush=True)


def accuracy(names, starts=5, steps=5000):
    """Each shipped policy's float32 forward passes against its float64 one, then the rewards of
    real trajectories collected with the compiled pass against those with one-row products."""
    print("max |action - float64 action| / half the action range, 2,000 observations ~ N(obs_mean, "
          "obs_std); the compiled pass's error / one-row products' error")
    print(f"{'env':<24}{'compiled':>10}{'one-row':>10}{'whole':>10}{'c/o':>7}")
    for name in names:
        env = env_cls(name)()
        ref, *passes = [make_policy(name, env, forward=f) for f in ("float64", "compiled", "rows", "whole")]
        obs = np.random.default_rng(5).normal(size=(2000, ref.obs_dim)) * ref.std + ref.mean
        half = np.max(ref.high - ref.low) / 2
        err = [np.abs(p(obs) - ref(obs)).max() / half for p in passes]
        print(f"{name:<24}{err[0]:>10.1e}{err[1]:>10.1e}{err[2]:>10.1e}{err[0] / err[1]:>7.2f}", flush=True)
    print(f"rewards of {starts} starts x {steps} fine steps (each env's default kwargs), compiled pass vs "
          f"one-row products: max |dr|, max |dr| / |r|, first fine step with a difference (of the "
          f"shortest pair), |dG| / |G| of the plain sums (largest over the starts), episode lengths equal; "
          f"whole = |dG| / |G| of whole-batch against one-row products, for scale")
    print(f"{'env':<24}{'max |dr|':>10}{'max rel':>10}{'first':>8}{'|dG|/|G|':>10}{'lengths':>9}{'whole':>12}")
    for name in names:
        cls, seeds = env_cls(name), np.arange(starts)
        env = cls()
        a, b, c = (cls.rollout_batch(seeds, make_policy(name, env, forward=f), horizon=steps)
                   for f in ("compiled", "rows", "whole"))
        same_len = all(len(x) == len(y) for x, y in zip(a, b))
        d = [np.abs(x[:len(y)] - y[:len(x)]) for x, y in zip(a, b)]
        rel = max(float(np.max(di / np.maximum(np.abs(y[:len(di)]), 1e-300))) for di, y in zip(d, b))
        first = min(int(np.argmax(di > 0)) if (di > 0).any() else len(di) for di in d)
        dg = [max(abs(x.sum() - y.sum()) / abs(y.sum()) for x, y in zip(u, b)) for u in (a, c)]
        print(f"{name:<24}{max(di.max() for di in d):>10.1e}{rel:>10.1e}{first:>8}{dg[0]:>10.1e}"
              f"{'yes' if same_len else 'no':>9}{dg[1]:>12.1e}", flush=True)


def env_cls(name):
    from mcquad.envs import env_class

    return env_class(f"mcquad/{name}-v0")


def collection(cls, name, seeds, steps, kwargs, nthread, width=None, forward=FORWARDS[0]):
    env = cls(**kwargs)
    policy = make_policy(name, env, width, forward)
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
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds of the policy-forward table")
    p.add_argument("--compile-time", action="store_true",
                   help="only the compiled forward pass's first-call times (compile, then cache load)")
    p.add_argument("--accuracy", action="store_true",
                   help="only the forward passes' float32 error and the rewards' differences on real "
                        "trajectories (compiled vs one-row products)")
    p.add_argument("--rss-child", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.rss_child:
        return rss_child(args.rss_child[0], int(args.rss_child[1]), int(args.rss_child[2]))
    if args.compile_time:
        return compile_time()
    if args.accuracy:
        return accuracy(args.envs)

    from mcquad.engines import default_jobs
    from mcquad.envs import env_class

    nthread = args.threads or default_jobs()
    forward_table(args.envs, args.width, rounds=args.rounds)
    if args.forward_only:
        return
    seeds = np.arange(args.starts)
    what = "the shipped dau/ENV policy" if args.width is None else f"a random 2x{args.width} MLP"
    print(f"policy: {what}; {args.starts} starts x {args.steps} fine steps, {nthread} threads, "
          f"median of {args.repeat} rounds; "
          f"steps/s (wall); ratio = collect / rollout, wall; cpu = the same ratio per CPU-second;\n"
          f"rows, whole = collect with one-row / whole-batch BLAS products; c/w, r/w = CPU seconds of "
          f"collect, rows / those of whole;\n"
          f"1000x50k = estimated wall time of 1,000 starts x the env's horizon; load = 1-min load average")
    print(f"{'env':<24}{'rollout':>10}{'batch':>10}{'collect':>10}{'rows':>10}{'whole':>10}{'ratio':>8}"
          f"{'cpu':>8}{'c/w':>7}{'r/w':>7}{'1000x50k':>12}{'load':>7}")
    for name in args.envs:
        cls = env_class(f"mcquad/{name}-v0")
        kwargs = NO_TERMINATION.get(name, {})
        env = cls(**kwargs)
        # The machine is shared: measure in back-to-back rounds and take medians,
        # the ratios per round, so that load changes hit both sides alike.
        # CPU rates (steps per CPU-second) are insensitive to other processes' load.
        rounds = np.array([(physics_rollout(env, seeds, args.steps, nthread),
                            physics_batch(env, seeds, args.steps, nthread),
                            *(collection(cls, name, seeds, args.steps, kwargs, nthread, args.width, forward=f)
                              for f in ("compiled", "rows", "whole")))
                           for _ in range(args.repeat)])
        phys, batch, coll, rows, whole = np.median(rounds[:, :, 0], axis=0)
        ratio = np.median(rounds[:, 2, 0] / rounds[:, 0, 0])
        cpu_ratio = np.median(rounds[:, 2, 1] / rounds[:, 0, 1])
        cw = np.median(rounds[:, 4, 1] / rounds[:, 2, 1])  # CPU-second ratio = inverse rate ratio
        rw = np.median(rounds[:, 4, 1] / rounds[:, 3, 1])
        full = 1000 * cls.horizon / coll / 60
        print(f"{name:<24}{phys:>10.0f}{batch:>10.0f}{coll:>10.0f}{rows:>10.0f}{whole:>10.0f}{ratio:>8.2f}"
              f"{cpu_ratio:>8.2f}{cw:>7.2f}{rw:>7.2f}{full:>8.0f} min{os.getloadavg()[0]:>7.1f}", flush=True)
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
