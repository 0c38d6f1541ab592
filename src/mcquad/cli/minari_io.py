"""``mcquad export-minari`` and ``mcquad import-minari``."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("export-minari", help="write a TrajectorySet as a local Minari dataset (HDF5)",
                       description=_export.__doc__)
    p.add_argument("dir", help="TrajectorySet directory")
    p.add_argument("--dataset-id", required=True, help="Minari id NAMESPACE/ENV/NAME-v0")
    p.add_argument("--force", action="store_true", help="replace an existing dataset of that id (default: refuse)")
    p.set_defaults(func=_export)

    p = sub.add_parser("import-minari", help="read a local Minari dataset into a TrajectorySet")
    p.add_argument("dataset_id", metavar="DATASET_ID", help="Minari id NAMESPACE/ENV/NAME-v0")
    p.add_argument("--out", required=True, help="TrajectorySet directory to write")
    p.add_argument("--force", action="store_true", help="replace an existing TrajectorySet output (default: refuse)")
    p.set_defaults(func=_import)


def _export(args) -> int:
    """Write a TrajectorySet as a Minari dataset under MINARI_DATASETS_PATH (rewards, sample times
    as observations, dt and the spec in metadata)."""
    from ..minari_io import export_minari

    ds = export_minari(args.dir, args.dataset_id, force=args.force)
    print(f"{ds.total_episodes} episodes, {ds.total_steps:,} steps -> Minari dataset {args.dataset_id} "
          f"({ds.storage.data_path})")
    return 0


def _import(args) -> int:
    from ..minari_io import import_minari

    ts = import_minari(args.dataset_id, args.out, force=args.force)
    print(f"{len(ts)} trajectories, {int(ts.lengths.sum()):,} samples, dt={ts.dt} -> {args.out}")
    return 0
