"""``mcquad evaluate``: a policy's value in an environment from at most B reward observations."""

from __future__ import annotations

import json

from ..collect import MAX_HORIZON
from .common import integer, parse_kwargs
from .data import MAX_BUDGET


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
    p.add_argument(
        "--method",
        default="auto",
        help="uniform, adaptive, global, causal, their -simpson variants, "
        "adaptive-coarse, shared, learner1d or auto (default)",
    )
    p.add_argument(
        "--param",
        type=float,
        default=None,
        help="the method's parameter (h, tol, max_points, n; auto: pilot fraction, default 0.2)",
    )
    p.add_argument(
        "--reward",
        default=None,
        metavar="MODULE:FN",
        help="reward fn(obs, action, next_obs) on batches, called only where observed "
        "(default: the env's reward)",
    )
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE",
                   help="env keyword arguments; VALUE is read as JSON when it parses (default: none)")
    p.add_argument("--gamma", type=float, default=1.0, help="discount per unit of time (default 1)")
    p.add_argument("--dt", type=float, default=None,
                   help="time per step (default: the env's unwrapped.dt, else 1 step)")
    p.add_argument("--horizon", type=integer(1, MAX_HORIZON), default=None,
                   help="at most this many steps per trajectory (default: the env's time limit)")
    p.add_argument("--seed", type=int, default=0,
                   help="trajectory m starts from reset(seed=SEED+m) (default: %(default)s)")
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (default 0.95)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    p.set_defaults(func=_evaluate)


def _evaluate(args) -> int:
    from ..evaluate import evaluate
    from ..policies.loaders import load_attr

    reward = load_attr(args.reward, "reward") if args.reward else None
    res = evaluate(
        args.env,
        args.policy,
        budget=args.budget,
        method=args.method,
        param=args.param,
        reward=reward,
        gamma=args.gamma,
        dt=args.dt,
        seed=args.seed,
        confidence=args.confidence,
        env_kwargs=parse_kwargs(args.env_kwargs),
        horizon=args.horizon,
    )
    pct = round(100 * res.confidence)
    chosen = f"{res.method} {res.param:g}" + (" (chosen by auto)" if res.requested == "auto" else "")
    print(
        f"{res.env}: value {res.value:.6g}, {pct}% interval [{res.ci_low:.6g}, {res.ci_high:.6g}] "
        f"(Student t; excludes quadrature bias)"
    )
    print(
        f"{res.n_trajectories} trajectories, {res.points_used:,} of {res.budget:,} observations "
        f"({res.points_per_trajectory:.1f} per trajectory), method {chosen}"
    )
    if res.bias_estimate is not None:
        print(f"auto's bias estimate per trajectory: {res.bias_estimate:.3g} ± {res.bias_se:.2g}")
    if args.json:
        print(json.dumps(res.to_dict()))
    return 0
