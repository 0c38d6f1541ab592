"""``mcquad sweep``, ``mcquad plot`` and ``mcquad reproduce``."""

from __future__ import annotations

from .common import add_engine_args, add_output_args, check_engine_args, integer
from .helptext import one_of


def _specs() -> str:
    from ..experiments.spec import shipped_specs

    return one_of(shipped_specs())


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a sweep spec (shipped name or TOML path)")
    p.add_argument("config", help=f"a shipped spec name ({_specs()}) or a TOML file")
    p.add_argument("--quick", action="store_true", help="the spec's reduced version (its [quick] table)")
    p.add_argument("--data-dir", default=None,
                   help="where collected data are cached (default: $MCQUAD_DATA_DIR, else OUT/data)")
    add_engine_args(p)
    add_output_args(p)
    p.set_defaults(func=_sweep)

    p = sub.add_parser("plot", help="figures and report.md of a finished sweep directory")
    p.add_argument("dir", help="a sweep's output directory (finished or not: plots what is there)")
    p.set_defaults(func=_plot)

    p = sub.add_parser("reproduce", help="collect + sweep + plot one of the paper's figures")
    p.add_argument("name", help=f"the spec to reproduce: {_specs()}")
    p.add_argument("--quick", action="store_true",
                   help="a reduced run (the spec's [quick] table: fewer starts and budgets)")
    p.add_argument("--n-starts", type=integer(1, 10**8), default=None,
                   help="start states per env (default: the spec's)")
    p.add_argument("--data-dir", default=None,
                   help="where collected data are cached (default: $MCQUAD_DATA_DIR, else OUT/data)")
    add_engine_args(p)
    add_output_args(p)
    p.set_defaults(func=_reproduce)


def _run(args, spec) -> int:
    from ..experiments.render import render
    from ..experiments.runner import run_sweep

    check_engine_args(args)
    spec.check_runnable()  # before anything is written
    run_sweep(spec, args.out, data_dir=args.data_dir, engine=args.engine, n_jobs=args.jobs,
              address=args.address, progress=not args.quiet, force=args.force, quick=args.quick)
    paths = render(args.out)
    print(f"results: {args.out}/results.parquet\nfigure:  {', '.join(paths['figure'])}\n"
          f"report:  {paths['report']}")
    return 0


def _sweep(args) -> int:
    from ..experiments.spec import load_spec

    return _run(args, load_spec(args.config, quick=args.quick))


def _plot(args) -> int:
    from ..experiments.render import render

    paths = render(args.dir)
    print(f"figure: {', '.join(paths['figure'])}\nreport: {paths['report']}")
    return 0


def _reproduce(args) -> int:
    from ..errors import InvalidArgument
    from ..experiments.spec import load_spec

    spec = load_spec(args.name, quick=args.quick)
    if spec.skip_missing_policies:  # envs whose policy is not shipped (DAU weights) are left out
        spec = spec.without_missing_policies()
    if args.n_starts is not None:
        if args.n_starts < 1:
            raise InvalidArgument(f"--n-starts must be >= 1, got {args.n_starts}")
        spec = spec.with_n_starts(args.n_starts)
    return _run(args, spec)
