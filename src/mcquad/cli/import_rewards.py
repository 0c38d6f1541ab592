"""``mcquad import-rewards``: reward trajectories from .npy, .npz, Parquet or CSV into a TrajectorySet."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "import-rewards",
        help="read reward trajectories from a file into a TrajectorySet",
        description="Formats: .npy (S, L_max) NaN-padded; .npz rewards + lengths or offsets; "
        ".parquet/.csv long form with columns episode, step or time, reward.",
    )
    p.add_argument("file", help="the .npy, .npz, .parquet or .csv file")
    p.add_argument("--out", required=True, help="TrajectorySet directory to write")
    p.add_argument(
        "--dt",
        type=float,
        default=None,
        help="time between samples (default: the time column's spacing, else 1)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing TrajectorySet output (default: refuse)")
    p.set_defaults(func=_import)


def _import(args) -> int:
    from ..reward_files import read_rewards

    ts = read_rewards(args.file, dt=args.dt)
    ts.save(args.out, overwrite=args.force)
    print(
        f"{len(ts)} trajectories, {int(ts.lengths.sum()):,} rewards "
        f"({ts.lengths.min():,}..{ts.lengths.max():,} "
        f"per trajectory), dt {ts.dt:g} -> {args.out}"
    )
    return 0
