"""``mcquad train-dau`` and ``mcquad export-policy`` (need torch, the ``train`` extra)."""

from __future__ import annotations

from pathlib import Path

from ..errors import DataError, InvalidArgument, McquadError
from .helptext import one_of


def _task_args(p, steps: int, over: str = "") -> None:
    """The arguments both trainers take first: the task, its control step, the transitions, the seed."""
    p.add_argument("env", help=f"the task: {one_of(_tasks())} (or its Gymnasium -v5 id)")
    p.add_argument("--dt", type=float, default=None, help="control step in seconds (default: the task's)")
    p.add_argument("--steps", type=int, default=steps,
                   help=f"transitions to collect in total{over} (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run (default: %(default)s)")


def register(subparsers) -> None:
    p = subparsers.add_parser("train-dau", help="train a DAU policy on a MuJoCo task",
                              description="Deep Advantage Updating on ENV (InvertedDoublePendulum, "
                              "Swimmer, Hopper, HalfCheetah, Ant, Pusher or their -v5 ids). Writes log.csv, "
                              "curves.png, last.pt/replay.pt (resume) and best.pt into --out.")
    _task_args(p, 200_000, ", over all envs")
    p.add_argument("--n-envs", type=int, default=8, help="envs stepped together (default: %(default)s)")
    p.add_argument("--utd", type=float, default=None, help="gradient updates per transition (default: 0.5)")
    p.add_argument("--batch", type=int, default=None, help="minibatch size (default: 256)")
    p.add_argument("--gamma", type=float, default=None, help="discount per second (default: the task's; with "
                   "--resume, changes the resumed run's discount)")
    p.add_argument("--lr", type=float, default=None,
                   help="RMSprop learning rate per second, used as lr*dt (default: the task's)")
    p.add_argument("--hidden", type=int, default=None, help="hidden units per layer (default: the task's)")
    p.add_argument("--warmup", type=int, default=None,
                   help="transitions of uniform random actions before learning (default: 10000); with "
                   "--resume from a checkpoint without its replay buffer, the transitions the policy "
                   "collects before updating again")
    p.add_argument("--out", required=True, type=Path,
                   help="run directory: log.csv, curves.png, last.pt, replay.pt, best.pt, snapshots/")
    p.add_argument("--resume", action="store_true",
                   help="continue from OUT/last.pt (with replay.pt), else OUT/best.pt "
                   "(refilling the replay buffer, --warmup transitions), with the run's own settings "
                   "but --steps, --gamma and --warmup")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    s = subparsers.add_parser("train-sac", help="train a policy by Stable-Baselines3's SAC on a MuJoCo task",
                              description="Soft actor-critic (Stable-Baselines3) on the fine-step env of "
                              "ENV, for a task DAU does not learn (Pusher). Writes log.csv, last.zip/replay.pkl "
                              "(resume), best.zip and snapshots/ into --out.")
    _task_args(s, 1_000_000)
    s.add_argument("--gamma", type=float, default=0.99 ** 20,
                   help="discount per second (default: %(default).4g, Gymnasium's usual 0.99 per 0.05 s step)")
    s.add_argument("--out", required=True, type=Path,
                   help="run directory: log.csv, last.zip, replay.pkl, best.zip, snapshots/")
    s.add_argument("--resume", action="store_true", help="continue from OUT/last.zip and OUT/replay.pkl")
    s.add_argument("--quiet", action="store_true", help="no line per evaluation")
    s.set_defaults(func=_train_sac)

    e = subparsers.add_parser("export-policy", help="export a DAU or SAC checkpoint as a NumPy .npz")
    e.add_argument("checkpoint", type=Path,
                   help="a train-dau checkpoint (DIR/best.pt) or a train-sac one (DIR/best.zip)")
    e.add_argument("--name", required=True, help="policy name, e.g. dau/Hopper")
    e.add_argument("--out", type=Path, default=None,
                   help="output .npz (default: the package's weights/NAME.npz)")
    e.set_defaults(func=_export)


def _tasks() -> list[str]:
    from ..dau.envs import TASKS  # no torch: the task table is plain data

    return list(TASKS)


def _trainer():
    """:mod:`mcquad.dau.trainer`, or one line saying how to install torch."""
    try:
        from ..dau import trainer
    except ImportError as e:
        if (e.name or "").split(".")[0] != "torch":
            raise
        raise InvalidArgument("needs torch (the train extra): install a CPU build of torch, then "
                              "pip install 'mcquad[train]'") from None
    return trainer


def _train(args) -> int:
    T = _trainer()
    kw = {k: getattr(args, k) for k in ("utd", "batch", "warmup") if getattr(args, k) is not None}
    cfg = T.Config(env=args.env, dt=args.dt, steps=args.steps, seed=args.seed, n_envs=args.n_envs,
                   gamma=args.gamma, lr=args.lr, hidden=args.hidden, **kw)
    refill = args.warmup if args.resume else None
    tr = T.train(cfg, args.out, resume=args.resume, quiet=args.quiet, refill=refill)
    print(f"trained {tr.t} transitions, {tr.updates} updates; best eval return rate {tr.best:.4g}; "
          f"checkpoints in {args.out}")
    return 0


def _train_sac(args) -> int:
    _trainer()  # torch, or one line saying how to install it
    try:
        import stable_baselines3  # noqa: F401

        from ..dau import sac
    except ImportError:
        raise InvalidArgument("needs Stable-Baselines3 (the sb3 extra): pip install 'mcquad[train,sb3]'") from None
    sac.train(args.env, args.out, steps=args.steps, seed=args.seed, gamma=args.gamma, dt=args.dt,
              resume=args.resume, quiet=args.quiet)
    print(f"checkpoints in {args.out}")
    return 0


def _export(args) -> int:
    from ..outputs import inside
    from ..policies import WEIGHTS_DIR

    T = _trainer()
    env = args.name[4:]
    if not args.name.startswith("dau/") or "/" in env:
        raise InvalidArgument(f"--name must look like dau/ENV, got {args.name!r}")
    inside(WEIGHTS_DIR, env)  # ENV names the weights file: a plain name, never a path out of it
    if not args.checkpoint.is_file():
        raise InvalidArgument(f"checkpoint {args.checkpoint} does not exist")
    out = args.out or WEIGHTS_DIR / f"{env}.npz"
    if args.checkpoint.suffix == ".zip":
        from ..dau import sac

        export = sac.export_npz
    else:
        export = T.export_npz
    try:
        print(export(args.checkpoint, args.name, out))
    except (McquadError, OSError):
        raise
    except Exception as e:  # torch's or SB3's loader on a file that is no checkpoint, or one lacking a key
        raise DataError(f"cannot read the checkpoint {str(args.checkpoint)!r} ({type(e).__name__}: {e}); "
                        "expected a train-dau best.pt or a train-sac best.zip") from None
    return 0
