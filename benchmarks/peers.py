"""Per-trajectory error against distinct points: python-adaptive's Learner1D next to mcquad's samplers.

    python benchmarks/peers.py [--starts 30] [--envs cartpole pendulum] [--pendulum-refine 20]
                               [--pendulum-seed 0] [--mujoco] [--mujoco-starts 10] [--placement N]

For each env, S reward trajectories; for each point count n in 5, 9, 17, 33,
65, 129, 200 the table shows, per method, the median over trajectories of
``|estimate - G|`` (G: the trapezoid over every sample) with at most n distinct
indices observed on each trajectory:

- ``learner1d``: ``adaptive.Learner1D`` with ``curvature_loss_function()`` on
  the reward as a function of the index on ``[0, L-1]``, each requested point
  snapped to the nearest index, intervals of length <= 1 never split (their
  loss is 0), the estimate the trapezoid over the distinct observed indices
  (:func:`learner1d_trace`, written here as a reference: one run per
  trajectory, read at every n);
- ``adaptive``: the paper's adaptive trapezoid (fine acceptance), per
  trajectory the best error over a tolerance grid among the tolerances using
  <= n points (an oracle choice, in its favour);
- ``global simpson`` / ``global trap``: :func:`mcquad.quadrature.global_adaptive`
  at ``max_points = n``; ``mcquad best`` is the smaller of their medians and
  ``adaptive``'s at each n (mcquad's best existing sampler at that count);
- ``neighbour``: :func:`mcquad.quadrature.neighbour` at ``max_points = n``.

The last columns are ``neighbour / learner1d`` and ``mcquad best / learner1d``.
``--placement N`` prints instead, per env, how often each pair of point sets
(Learner1D's first N distinct indices, ``neighbour``'s at ``max_points = N``) occurs.

Envs (cheap, smooth rewards, dt = 1 fine step):

- ``cartpole``: ``mcquad/CartPole-v0``, ``cartpole/drop``, ``refine = 100``,
  the smooth reward (the ``compare`` setting: ~5,300 samples, flat, then a
  fall to 0 whose end has a square-root shape);
- ``pendulum``: Gymnasium's own ``Pendulum-v1`` with its time step divided by
  ``--pendulum-refine`` (``env.unwrapped.dt``; Gymnasium's 0.05 s would give
  200 samples per trajectory), 200 base steps, a hand-written energy-pumping
  swing-up with a PD catch near the top (:func:`pendulum_policy`), reset
  seeds ``--pendulum-seed`` onwards;
- ``--mujoco``: Hopper, Swimmer, HalfCheetah and Ant, each ``mcquad/<Env>-v0``
  with the policy ``dau/<Env>``, ``--mujoco-starts`` (10) starts x 20,000 steps,
  rewards smoothed as ``compare`` does (:data:`mcquad.smoothing.SMOOTHING_DEGREE`:
  degree 7 for Hopper and Swimmer, 5 for HalfCheetah and Ant).  Collecting 10
  starts takes 10-40 s per env (Ant the longest).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mcquad import quadrature as q

COUNTS = (5, 9, 17, 33, 65, 129, 200)


def learner1d_steps(y, top):
    """Learner1D (curvature loss, snapped, one-step floor) on ``y[0..L-1]``: yields the sorted distinct
    indices observed after each new one, up to ``top`` or until every interval has length <= 1.

    Points are asked one at a time and the learner is told the snapped index
    (so it never holds a non-integer x and never asks a duplicate).  dt = 1, no discount.
    """
    import adaptive
    from adaptive.learner.learner1D import curvature_loss_function, uses_nth_neighbors

    L = len(y)
    span = L - 1
    base = curvature_loss_function()

    @uses_nth_neighbors(1)
    def loss(xs, ys):
        if (xs[2] - xs[1]) * span <= 1 + 1e-9:  # the scaled interval, back in samples
            return 0.0
        return base(xs, ys)

    learner = adaptive.Learner1D(lambda x: y[int(x)], bounds=(0, span), loss_per_interval=loss)
    seen: set[int] = set()
    while len(seen) < min(L, top):
        if len(seen) >= 2 and learner.loss() == 0:
            return
        (x,), _ = learner.ask(1, tell_pending=False)
        k = int(np.floor(x + 0.5))
        new = k not in seen
        seen.add(k)
        learner.tell(k, float(y[k]))
        if new:
            yield np.array(sorted(seen))


def learner1d_trace(y, counts):
    """:func:`learner1d_steps` read at every count of ``counts``: ``{n: trapezoid estimate}``."""
    v = np.asarray(y, np.float64)
    return {len(ks): float(np.sum(np.diff(ks) * (v[ks][1:] + v[ks][:-1]) / 2))
            for ks in learner1d_steps(y, max(counts)) if len(ks) in counts}


def placement(title, rs, n):
    """Print how often each pair (Learner1D's, ``neighbour``'s first ``n`` distinct points) occurs,
    as fractions of the trajectory rounded to 0.01."""
    tally = {}
    for r in rs:
        span = len(r) - 1
        a = next((ks for ks in learner1d_steps(r, n) if len(ks) == n), None)
        b = q.neighbour(r, max_points=n).pivots
        key = tuple(tuple(round(float(k) / span, 2) for k in p) if p is not None else None for p in (a, b))
        tally[key] = tally.get(key, 0) + 1
    print(f"{title}: where the first {n} distinct points go, over {len(rs)} trajectories")
    for (a, b), c in sorted(tally.items(), key=lambda kv: -kv[1]):
        print(f"  {c:4d}x  learner1d {a}  neighbour {b}")


def pendulum_policy(obs) -> float:
    """Energy pumping (full torque along the velocity while below the upright energy), PD near the top."""
    c, s, thd = (float(v) for v in obs)
    th = np.arctan2(s, c)
    if c > 0.85:
        return -10.0 * th - 2.0 * thd
    energy = thd * thd / 6 + 7.5 * (c - 1)  # zero at rest upright (per m l^2, times 3)
    if thd == 0:
        return 1.0
    return 2.0 * np.sign(thd) if energy < 0 else -0.5 * np.sign(thd)


def pendulum(n, refine, seed=0):
    """n reward trajectories of Gymnasium's Pendulum-v1 at dt = 0.05/refine s, 200*refine steps each."""
    import gymnasium as gym

    env = gym.make("Pendulum-v1").unwrapped
    env.dt = env.dt / refine
    steps = 200 * refine
    out = []
    for s in range(n):
        obs, _ = env.reset(seed=seed + s)
        rs = np.empty(steps)
        for i in range(steps):
            obs, rs[i], *_ = env.step(np.array([pendulum_policy(obs)], dtype=np.float32))
        out.append(rs)
    return out


def cartpole(n):
    from mcquad.collect import collect

    ts = collect("mcquad/CartPole-v0", "cartpole/drop", n_starts=n, progress=False,
                 env_kwargs={"refine": 100, "reward": "smooth"})
    return [np.asarray(ts[s], np.float64) for s in range(n)]


MUJOCO = ("Hopper", "Swimmer", "HalfCheetah", "Ant")


def mujoco(name, n=10, steps=20_000):
    """n smoothed reward trajectories of ``mcquad/<name>-v0`` under ``dau/<name>``, ``steps`` fine steps each."""
    from mcquad.collect import collect
    from mcquad.smoothing import SMOOTHING_DEGREE, smooth_set

    ts = collect(f"mcquad/{name}-v0", f"dau/{name}", n_starts=n, horizon=steps, progress=False)
    ts = smooth_set(ts, SMOOTHING_DEGREE[name])
    return [np.asarray(ts[s], np.float64) for s in range(n)]


def table(rs, counts=COUNTS):
    """Median |error| per method and count: ``{method: (len(counts),) array}``."""
    G = np.array([q.full(r) for r in rs])
    C = list(counts)
    res = {}
    res["learner1d"] = [[learner1d_trace(r, set(C)).get(n, np.nan) for n in C] for r in rs]
    tols = np.geomspace(1e-8, 1e5, 120)
    vals, pts = q.adaptive_many_tols(rs, tols)  # (T, S)
    res["adaptive"] = [[np.min(np.abs(vals[pts[:, s] <= n, s] - G[s]), initial=np.inf) for n in C]
                       for s in range(len(rs))]
    res["global simpson"] = [[q.global_adaptive(r, max_points=n, rule="simpson").value for n in C]
                             for r in rs]
    res["global trap"] = [[q.global_adaptive(r, max_points=n).value for n in C] for r in rs]
    res["neighbour"] = [[q.neighbour(r, max_points=n).value for n in C] for r in rs]
    out = {}
    for name, v in res.items():
        v = np.array(v, np.float64)
        err = v if name == "adaptive" else np.abs(v - G[:, None])
        out[name] = np.median(err, axis=0)
    out["mcquad best"] = np.min([out["adaptive"], out["global simpson"], out["global trap"]], axis=0)
    return out


def show(title, rs, counts=COUNTS):
    t0 = time.perf_counter()
    out = table(rs, counts)
    L = np.array([len(r) for r in rs])
    G = np.array([q.full(r) for r in rs])
    print(f"\n{title}: {len(rs)} trajectories, L {L.min()}-{L.max()}, median |G| {np.median(np.abs(G)):.4g} "
          f"({time.perf_counter() - t0:.0f} s)")
    names = ["learner1d", "adaptive", "global simpson", "global trap", "mcquad best", "neighbour"]
    print("median |estimate - G| per trajectory, at most n distinct indices observed")
    print(f"{'n':>5s}" + "".join(f"{k:>15s}" for k in names) + f"{'neigh/L1D':>11s}{'best/L1D':>10s}")
    for j, n in enumerate(counts):
        row = "".join(f"{out[k][j]:15.3g}" for k in names)
        print(f"{n:5d}{row}{out['neighbour'][j] / out['learner1d'][j]:11.3g}"
              f"{out['mcquad best'][j] / out['learner1d'][j]:10.3g}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--envs", nargs="*", default=["cartpole", "pendulum"], choices=["cartpole", "pendulum"],
                    help="the cheap envs (none: only the MuJoCo ones)")
    ap.add_argument("--pendulum-refine", type=int, default=20)
    ap.add_argument("--pendulum-seed", type=int, default=0, help="reset seed of the first Pendulum trajectory")
    ap.add_argument("--mujoco", action="store_true",
                    help="also Hopper, Swimmer, HalfCheetah and Ant (20,000 steps each)")
    ap.add_argument("--mujoco-starts", type=int, default=10, help="starts per MuJoCo env")
    ap.add_argument("--placement", type=int, metavar="N",
                    help="instead of the error table, where Learner1D and neighbour put their first N points")
    args = ap.parse_args(argv)
    report = show if args.placement is None else (lambda title, rs: placement(title, rs, args.placement))
    if "cartpole" in args.envs:
        report("CartPole-smooth (cartpole/drop, refine 100)", cartpole(args.starts))
    if "pendulum" in args.envs:
        report(f"Gymnasium Pendulum-v1 (dt = 0.05/{args.pendulum_refine} s)",
             pendulum(args.starts, args.pendulum_refine, args.pendulum_seed))
    if args.mujoco:
        from mcquad.smoothing import SMOOTHING_DEGREE

        for name in MUJOCO:
            report(f"{name}-smooth (dau/{name}, 20,000 steps, smoothed degree {SMOOTHING_DEGREE[name]})",
                 mujoco(name, args.mujoco_starts))


if __name__ == "__main__":
    main()
