"""``mcquad collect`` and ``mcquad estimate``."""

from __future__ import annotations

import time

import numpy as np

from ..collect import MAX_HORIZON, MAX_STARTS
from ..errors import InvalidArgument
from ..estimator import MAX_BUDGET, MAX_TRIALS
from ..progress import progress_bar
from .common import INT64_MAX, add_engine_args, add_output_args, check_engine_args, integer, parse_kwargs
from .helptext import method_names, method_parameters, one_of, rule_names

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

    per_start = method_names(per_start_only=True)
    budgeted = [m for m in method_names() if m not in per_start]
    p = sub.add_parser("estimate", help="budgeted Monte-Carlo value estimate from a TrajectorySet",
                       description="Estimate each trajectory's return with METHOD, then draw trajectories "
                       "until B observations are spent, TRIALS times; print the mean estimate and its mean "
                       "absolute error against the full fine grid.")
    p.add_argument("data", help="TrajectorySet directory (from collect, import-rewards or import-minari)")
    p.add_argument("--method", default="adaptive",
                   help=f"a per-start method: {one_of(per_start)} (default: %(default)s; "
                   f"{one_of(budgeted)} need the budget: run them with evaluate or in a sweep)")
    p.add_argument("--param", type=float, required=True,
                   help=f"the method's parameter: {method_parameters(per_start_only=True)}")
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
    p.add_argument("--rule", default=None,
                   help=f"quadrature rule: {one_of(rule_names())} (default: trapezoid); not for learner1d")
    p.add_argument("--accept", default=None,
                   help="adaptive only: value an accepted interval by its fine (two-halves) estimate or "
                   "its coarse one, fine or coarse (default: fine, as the paper's authors ran it)")
    p.add_argument("--interval", choices=("total", "mc"), default="total",
                   help="the interval printed: total (Monte-Carlo and quadrature error) or mc (Student t, "
                   "the Monte-Carlo error alone) (default: %(default)s)")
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
    from ..experiments.methods import get_method
    from ..trajectories import TrajectorySet
    from ..values import returns_from_arrays, sampler_dt

    method = get_method(args.method)
    if method.per_start is None:
        raise InvalidArgument(f"method {args.method!r} runs only inside a sweep (it needs the budget)")
    options = {k: v for k, v in (("rule", args.rule), ("accept", args.accept)) if v is not None}
    param = method.check_value(args.param, f"--param ({method.parameter} of {args.method})")
    known = tuple(method.options)
    for k in options:
        if k not in known:
            raise InvalidArgument(f"--{k} does not apply to method {args.method!r} "
                                  f"(it takes {', '.join('--' + o for o in known) or 'no options'})")
    ts = TrajectorySet.load(args.data)
    dt = sampler_dt(args.value, ts.dt)
    values, costs = method.per_start(ts, param, dt=dt, gamma=args.gamma, **options)
    full = quad.full_many(ts, dt=dt, gamma=args.gamma)
    # the return is the sampler's value at dt plus both (always observed) ends: the bias of one is
    # the bias of the other, so the probe below works on the sampler's own values
    sampled = values
    if args.value == "return":
        values = returns_from_arrays(values, costs, ts, args.gamma)
        full = returns_from_arrays(full, ts.lengths, ts, args.gamma)
    truth = float(np.mean(full))
    # many trials take minutes (about a millisecond each, the probe's as many again): a bar then
    bar = progress_bar(args.trials * (2 if args.interval == "total" else 1), "trials",
                       enabled=not args.quiet and args.trials >= PROGRESS_TRIALS, unit="trial")
    gens = trial_generators(args.trials, args.seed, str(args.data), args.method, args.param, args.budget)
    gens.on_make = bar.update
    with bar:  # closed on any exit, before the result is printed in full
        tr = budgeted_trials(values, costs, args.budget, gens)
        ok = tr.feasible
        err = np.abs(tr.estimate[ok] - truth)
        print(f"value kind              {args.value}")
        print(f"true value (fine grid)  {truth:.6g}")
        print(f"points per trajectory   {costs.mean():.4g} (h_hat {quad.h_hat(ts.lengths, costs):.4g})")
        if ok.any():
            print(f"mean estimate           {tr.estimate[ok].mean():.6g}")
            print(f"mean |error|            {err.mean():.4g}")
            print(f"trajectories per trial  {tr.n_trajectories[ok].mean():.4g}")
        print(f"infeasible trials       {int((~ok).sum())} of {args.trials}")
        if ok.any():
            from ..estimator import interval, probe, reference_table

            pr = None
            if args.interval == "total":  # the bias probe beside each trial, its points reported
                ref = reference_table(ts, float(costs.mean()), dt=dt, gamma=args.gamma)
                gens = trial_generators(args.trials, args.seed, str(args.data), args.method, args.param,
                                        args.budget, "probe")
                gens.on_make = bar.update
                pr = probe([((1.0, sampled, costs),)] * args.trials, ref, gens)
            iv = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr, kind=args.interval)
            cov = iv.covers(truth)[ok]
            print(f"interval ({args.interval}) holds v  {int(cov.sum())} of {int(ok.sum())} trials, mean half-width "
                  f"{np.mean(iv.half_width[ok]):.4g} (Monte Carlo {np.mean(iv.mc_half_width[ok]):.4g})")
            if pr is not None:
                print(f"bias estimate           {np.nanmean(pr.bias[ok]):.4g} (probe {pr.n} starts, "
                      f"{np.nanmean(pr.points[ok]):,.0f} points beside each trial's budget)")
    return 0
