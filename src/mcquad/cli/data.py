"""``mcquad collect`` and ``mcquad estimate``."""

from __future__ import annotations

import time

import numpy as np

from ..collect import MAX_HORIZON, MAX_STARTS
from ..errors import InvalidArgument
from ..estimator import MAX_BUDGET, MAX_TRIALS
from ..progress import progress_bar
from .common import INT64_MAX, add_engine_args, add_output_args, check_engine_args, integer, parse_kwargs
from .helptext import add_method_args, method_options

PROGRESS_TRIALS = 10_000  # estimate shows a bar of its trials from this many on


def register(sub) -> None:
    p = sub.add_parser("collect", help="collect reward trajectories into a TrajectorySet",
                       description="Collect S reward trajectories of a policy, "
                                   "start s = reset(seed=seed0+s).")
    p.add_argument("env", help="environment id, e.g. mcquad/CartPole-v0 (an mcquad env or any registered Gymnasium id)")
    p.add_argument("--policy", required=True,
                   help="a shipped policy name (e.g. cartpole/drop, dau/Hopper), module:attr, path/to/file.py:attr, "
                   "sb3:model.zip or onnx:policy.onnx")
    p.add_argument("--n-starts", type=integer(1, MAX_STARTS), required=True, help="number of start states S")
    p.add_argument("--refine", type=integer(1, 10**6), default=None,
                   help="fine steps per base step (classic control envs; default: the env's)")
    p.add_argument("--horizon", type=integer(1, MAX_HORIZON), default=None,
                   help="fine steps per trajectory (default: the env's)")
    p.add_argument("--seed0", type=integer(0, INT64_MAX), default=0,
                   help="reset seed of the first start state (default: %(default)s)")
    p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE",
                   help="an env keyword argument, repeatable; VALUE is read as JSON when it parses (default: none)")
    add_engine_args(p)
    add_output_args(p)
    p.set_defaults(func=_collect, engine=None)

    p = sub.add_parser("estimate", help="budgeted Monte-Carlo value estimate from a TrajectorySet",
                       description="Estimate each trajectory's return with METHOD, then draw trajectories "
                       "until B observations are spent, TRIALS times; print the mean estimate and its mean "
                       "absolute error against the full fine grid.")
    p.add_argument("data", help="TrajectorySet directory (from collect, import-rewards or import-minari)")
    add_method_args(p, default="adaptive", param_required=False)
    p.add_argument("--budget", type=integer(1, MAX_BUDGET), required=True,
                   help="total observations B per trial")
    p.add_argument("--trials", type=integer(1, MAX_TRIALS), default=100,
                   help="independent budgeted trials (default: %(default)s)")
    p.add_argument("--seed", type=integer(0, INT64_MAX), default=0,
                   help="seed of the trials' draws of trajectories (default: %(default)s)")
    p.add_argument("--value", choices=("return", "integral"), default="return",
                   help="return: sum of gamma^k r_k over the samples, gamma per sample (default); "
                   "integral: the paper's time integral, gamma per unit of time")
    p.add_argument("--gamma", type=float, default=1.0,
                   help="discount, per sample (return) or per unit of the set's time dt (integral) "
                   "(default: %(default)s, undiscounted)")
    p.add_argument("--interval", choices=("total", "mc"), default="total",
                   help="the interval printed: total (Monte-Carlo and quadrature error) or mc (Student t, "
                   "the Monte-Carlo error alone; a budget-aware method's is mc) (default: %(default)s)")
    p.set_defaults(func=_estimate)


def _collect(args) -> int:
    from ..collect import collect

    check_engine_args(args)
    kwargs = parse_kwargs(args.env_kwarg)
    if args.refine is not None:
        if kwargs.get("refine", args.refine) != args.refine:  # which one was meant? never one silently
            raise InvalidArgument(f"--refine {args.refine} and --env-kwarg refine={kwargs['refine']!r} disagree; "
                                  "give one of them")
        kwargs["refine"] = args.refine
    t0 = time.perf_counter()
    ts = collect(args.env, args.policy, args.n_starts, seed0=args.seed0, horizon=args.horizon,
                 env_kwargs=kwargs, out=args.out, force=args.force, engine=args.engine, n_jobs=args.jobs,
                 address=args.address, progress=not args.quiet)
    dt = time.perf_counter() - t0
    steps = int(ts.lengths.sum())
    print(f"{len(ts)} trajectories, {steps:,} fine steps "
          f"({ts.lengths.min():,}..{ts.lengths.max():,} per start) "
          f"in {dt:.1f} s ({steps / max(dt, 1e-9):,.0f} steps/s) -> {args.out}")
    return 0


def _estimate(args) -> int:
    from .. import quadrature as quad
    from ..estimator import budgeted_trials, trial_generators
    from ..experiments.methods import resolve
    from ..trajectories import TrajectorySet
    from ..values import returns_from_arrays, sampler_dt

    method, options = resolve(args.method, method_options(args), where="--method")
    param = method.default if args.param is None else args.param
    if param is None:
        raise InvalidArgument(f"method {args.method!r} needs --param (its {method.parameter})")
    param = method.check_value(param, f"--param ({method.parameter} of {method.name})")
    per_start = method.per_start is not None  # else budget-aware: it runs its trials itself
    if not per_start and args.value != "integral":
        raise InvalidArgument(f"method {method.name!r} plans its own trials over integrals: give --value "
                              "integral (evaluate gives its return)")
    ts = TrajectorySet.load(args.data)
    dt = sampler_dt(args.value, ts.dt)
    full = quad.full_many(ts, dt=dt, gamma=args.gamma)
    if per_start:
        values, costs = method.per_start(ts, param, dt=dt, gamma=args.gamma, **options)
        # the return is the sampler's value at dt plus both (always observed) ends: the bias of one is
        # the bias of the other, so the probe below works on the sampler's own values
        sampled = values
        if args.value == "return":
            values = returns_from_arrays(values, costs, ts, args.gamma)
            full = returns_from_arrays(full, ts.lengths, ts, args.gamma)
    truth = float(np.mean(full))
    kind = args.interval if per_start else "mc"
    # many trials take minutes (about a millisecond each, the probe's as many again): a bar then
    bar = progress_bar(args.trials * (2 if kind == "total" else 1), "trials",
                       enabled=not args.quiet and args.trials >= PROGRESS_TRIALS, unit="trial")
    gens = trial_generators(args.trials, args.seed, str(args.data), args.method, args.param, args.budget)
    gens.on_make = bar.update
    with bar:  # closed on any exit, before the result is printed in full
        if per_start:
            tr = budgeted_trials(values, costs, args.budget, gens)
            points = f"{costs.mean():.4g} (h_hat {quad.h_hat(ts.lengths, costs):.4g})"
        else:
            res = method.trials(ts, param, args.budget, gens, dt=dt, gamma=args.gamma, **options)
            tr, points = res.trials, f"{res.mean_points:.4g} (pilots included)"
        ok = tr.feasible
        err = np.abs(tr.estimate[ok] - truth)
        print(f"value kind              {args.value}")
        print(f"true value (fine grid)  {truth:.6g}")
        print(f"points per trajectory   {points}")
        if ok.any():
            print(f"mean estimate           {tr.estimate[ok].mean():.6g}")
            print(f"mean |error|            {err.mean():.4g}")
            print(f"trajectories per trial  {tr.n_trajectories[ok].mean():.4g}")
        print(f"infeasible trials       {int((~ok).sum())} of {args.trials}")
        if ok.any():
            from ..estimator import interval, probe, reference_table

            pr = None
            if kind == "total":  # the bias probe beside each trial, its points reported
                ref = reference_table(ts, float(costs.mean()), dt=dt, gamma=args.gamma)
                gens = trial_generators(args.trials, args.seed, str(args.data), args.method, args.param,
                                        args.budget, "probe")
                gens.on_make = bar.update
                pr = probe([((1.0, sampled, costs),)] * args.trials, ref, gens)
            iv = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr, kind=kind)
            cov = iv.covers(truth)[ok]
            print(f"interval ({kind}) holds v  {int(cov.sum())} of {int(ok.sum())} trials, mean half-width "
                  f"{np.mean(iv.half_width[ok]):.4g} (Monte Carlo {np.mean(iv.mc_half_width[ok]):.4g})")
            if pr is not None:
                print(f"bias estimate           {np.nanmean(pr.bias[ok]):.4g} (probe {pr.n} starts, "
                      f"{np.nanmean(pr.points[ok]):,.0f} points beside each trial's budget)")
    return 0
