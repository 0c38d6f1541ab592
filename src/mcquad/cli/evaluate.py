"""``mcquad evaluate``: a policy's value in an environment from at most B reward observations."""

from __future__ import annotations

import json
import sys

from ..collect import MAX_HORIZON
from ..estimator import MAX_BUDGET
from .common import INT64_MAX, integer, parse_kwargs
from .helptext import add_method_args, method_options


def register(sub) -> None:
    p = sub.add_parser(
        "evaluate",
        help="estimate a policy's value under an observation budget",
        description="Simulate trajectories from reset(seed=SEED+m), observe each at the points the "
        "method chooses, and print the estimate with its Student-t interval (which "
        "does not include the quadrature's bias).",
    )
    p.add_argument("env", help="an mcquad env id or any registered Gymnasium id, e.g. Pendulum-v1")
    p.add_argument(
        "--policy",
        required=True,
        help="a shipped policy name, module:attr, path/to/file.py:attr, sb3:model.zip or onnx:policy.onnx",
    )
    p.add_argument("--budget", type=integer(1, MAX_BUDGET), required=True,
                   help="observations B the evaluation may charge")
    add_method_args(p, default="auto", param_required=False)
    p.add_argument(
        "--reward",
        default=None,
        metavar="MODULE:FN",
        help="reward fn(obs, action, next_obs) on batches, called only where observed "
        "(default: the env's reward)",
    )
    p.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="an env keyword argument, repeated for more, as collect takes them; VALUE is read "
                   "as JSON when it parses (default: none)")
    p.add_argument("--env-kwargs", nargs="*", default=[], dest="env_kwargs_old", metavar="KEY=VALUE",
                   help="the older spelling: several KEY=VALUE after one flag (default: none)")
    p.add_argument("--value", choices=("return", "integral"), default="return",
                   help="return: sum of gamma^k r_k, gamma per step, as a Gymnasium loop or SB3 sums it "
                   "(default); integral: the paper's time integral, gamma per unit of time")
    p.add_argument("--gamma", type=float, default=1.0,
                   help="discount, per step (return) or per unit of time (integral) (default 1)")
    p.add_argument("--dt", type=float, default=None,
                   help="time per step of an env without its own (default: the env's unwrapped.dt, else 1 "
                   "step); an env's own time step cannot be changed, so another is refused")
    p.add_argument("--horizon", type=integer(1, MAX_HORIZON), default=None,
                   help="at most this many steps per trajectory (default: the env's time limit)")
    p.add_argument("--seed", type=integer(0, INT64_MAX // 2), default=None,
                   help="trajectory m starts from reset(seed=SEED+m) (default: a fresh seed, reported)")
    p.add_argument("--stochastic", action="store_true",
                   help="sample an SB3 model's actions (default: its deterministic ones)")
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (default 0.95)")
    p.add_argument("--interval", choices=("total", "mc"), default="total",
                   help="total (default): the interval holds the Monte-Carlo and the quadrature error (a "
                   "bias probe of 16 trajectories against a finer reference, charged to the budget); mc: "
                   "the Student-t interval of the Monte-Carlo error alone")
    p.add_argument("--json", action="store_true",
                   help="print only one JSON object on stdout (everything else goes to stderr)")
    p.add_argument("--per-trajectory", action="store_true",
                   help="with --json: also each trajectory's estimate, points and seed")
    p.set_defaults(func=_evaluate)


def _evaluate(args) -> int:
    import contextlib

    from ..evaluate import evaluate
    from ..policies.loaders import load_attr

    reward = load_attr(args.reward, "reward") if args.reward else None
    # With --json, stdout carries the JSON object alone: whatever else prints (a policy's own
    # prints included) goes to stderr.
    to_stderr = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    with to_stderr:
        res = evaluate(
            args.env,
            args.policy,
            budget=args.budget,
            method=args.method,
            param=args.param,
            options=method_options(args),
            reward=reward,
            value=args.value,
            gamma=args.gamma,
            dt=args.dt,
            seed=args.seed,
            confidence=args.confidence,
            env_kwargs=parse_kwargs(list(args.env_kwargs_old) + list(args.env_kwarg)),
            horizon=args.horizon,
            deterministic=not args.stochastic,
            interval=args.interval,
            progress=not args.quiet,
        )
    summary(res, sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(res.to_dict(arrays=args.per_trajectory)))
    return 0


def summary(res, file) -> None:
    """The result in a few lines of text (value and interval; trajectories and points; the probe)."""
    pct = round(100 * res.confidence)
    options = "".join(f" {k}={v}" for k, v in res.options.items())
    chosen = f"{res.method} {res.param:g}{options}" + (" (chosen by auto)" if res.requested == "auto" else "")
    kind = "return (gamma per step)" if res.value_kind == "return" else "integral (gamma per unit of time)"
    what = ("Monte-Carlo and quadrature error" if res.interval == "total"
            else "Student t; excludes quadrature bias")
    print(f"{res.env}: {kind} {res.value:.6g}, {pct}% interval [{res.ci_low:.6g}, {res.ci_high:.6g}] ({what})",
          file=file)
    print(
        f"{res.n_trajectories} trajectories, {res.points_used:,} of {res.budget:,} observations "
        f"({res.points_per_trajectory:.1f} per trajectory), method {chosen}, seed {res.seed}",
        file=file,
    )
    if res.interval == "total":
        print(f"bias probe: {res.bias_estimate:.3g} ± {res.bias_se:.2g} (16 trajectories, {res.probe_points:,} "
              f"points); Monte-Carlo half-width {res.mc_half_width:.3g}, quadrature term {res.quad_term:.3g}",
              file=file)
    if res.interval_note:
        print(f"note: {res.interval_note}", file=file)
