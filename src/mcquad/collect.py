"""Batched rollouts -> TrajectorySet.

Start state ``s`` is the state after ``env.reset(seed=seed0 + s)``.  Seeds are
split into chunks, each chunk is one job run by the env class's batched
simulator (``rollout_batch`` of :class:`mcquad.envs.protocol.BatchedEnv`,
whose names this module reads directly), and each finished chunk is written atomically
to ``<out>.partial/`` so an interrupted collection resumes where it stopped.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import uuid
import zipfile
from pathlib import Path

import numpy as np

from .engines import default_jobs, run_jobs
from .envs import env_class
from .errors import DataError, InvalidArgument, OutputExists, checked_policy
from .memory import available_memory, check_memory
from .outputs import check_no_foreign, check_owned, check_target, is_empty_dir, lock, made_dirs, mark, remove_own
from .policies import fingerprint, resolve
from .progress import progress_bar
from .provenance import git_revision
from .trajectories import TrajectorySet, write_set

MAX_STARTS = 10**8  # start states per collection
MAX_HORIZON = 10**9  # fine steps per trajectory
STEP_BYTES = 24  # what a rollout holds per (start, fine step): its reward buffer, the trajectory's copy, slack


def _check_int(name: str, value, lo: int, hi: int) -> None:
    integral = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not integral or not lo <= value <= hi:
        raise InvalidArgument(f"{name} must be an integer in [{lo:,}, {hi:,}], got {value!r}")


def collection_spec(env_id: str, policy, n_starts: int, *, seed0: int = 0, horizon: int | None = None,
                    env_kwargs: dict | None = None) -> dict:
    """The keys that identify a collection: equal specs give identical sets."""
    spec = {"env_id": env_id, "env_kwargs": dict(sorted((env_kwargs or {}).items())),
            "policy": policy if isinstance(policy, str) else getattr(policy, "name", repr(policy)),
            "n_starts": int(n_starts), "seed0": int(seed0), "horizon": horizon}
    digest = fingerprint(policy) if isinstance(policy, str) else None
    if digest:
        spec["policy_weights_sha256"] = digest
    return spec


def _chunk_job(job, on_steps=None):
    env_id, policy, seeds, horizon, env_kwargs, path = job
    if path is not None and Path(path).is_file():
        return path
    cls = env_class(env_id)
    # the policy's own failures and non-finite actions are one line naming it, not an env's traceback
    checked = checked_policy(resolve(policy), name=policy if isinstance(policy, str) else None)
    rewards = cls.rollout_batch(seeds, checked, horizon=horizon, on_steps=on_steps, **env_kwargs)
    for s, r in zip(seeds, rewards):
        r = np.asarray(r)
        if r.dtype.kind not in "biuf" or not np.isfinite(r).all():
            i = int(np.flatnonzero(~np.isfinite(r.astype(np.float64)))[0]) if r.dtype.kind in "biuf" else 0
            raise DataError(f"env {env_id!r} gave a non-finite reward ({r[i]!r}) at step {i} of the start with "
                            f"reset seed {s}; a set holds finite rewards only")
    lengths = np.array([len(r) for r in rewards], dtype=np.int64)
    flat = np.concatenate(rewards) if rewards else np.zeros(0)
    if path is None:
        return lengths, flat
    tmp = Path(path).with_suffix(".tmp.npz")
    np.savez(tmp, lengths=lengths, rewards=flat)
    tmp.replace(path)
    return path


def _serial_with_steps(jobs, horizon: int, desc: str, progress: bool) -> list:
    """Run the chunks in this process under one bar of (start, fine step) pairs, i.e. in steps/s.

    ``horizon``: fine steps of a trajectory that does not terminate (``trajectory_steps``).
    """
    def on_disk(job):
        return job[-1] is not None and Path(job[-1]).is_file()

    out = []
    n = horizon or 0  # an env without a horizon: a bar without a total
    total = n * sum(len(job[2]) for job in jobs) or None
    done = n * sum(len(job[2]) for job in jobs if on_disk(job))  # resumed: not in the rate
    with progress_bar(total, desc, progress, unit="step", unit_scale=True, initial=done,
                      smoothing=0.05) as bar:
        for job in jobs:
            out.append(_chunk_job(job) if on_disk(job) else _chunk_job(job, on_steps=bar.update))
    return out


def _chunk_part(res, key: str) -> np.ndarray:
    """``key`` ("lengths" or "rewards") of a finished chunk: in memory, or its file in ``.partial``."""
    if not isinstance(res, str):
        return res[0] if key == "lengths" else res[1]
    try:
        with np.load(res, allow_pickle=False) as z:
            return z[key]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise DataError(f"partial chunk {res!r} is corrupt ({e}); run the collection again to recollect it"
                        ) from None


def _chunk_damage(path: Path, n_seeds: int) -> str | None:
    """Why the finished chunk file ``path`` of ``n_seeds`` starts cannot be used, or None if it can.

    Read whole (the zip's CRCs catch a flipped byte), its lengths must count ``n_seeds`` positive
    lengths adding up to its rewards, every one finite.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            lengths, rewards = z["lengths"], z["rewards"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        return f"unreadable: {e}"
    if (lengths.ndim != 1 or lengths.dtype.kind not in "iu" or len(lengths) != n_seeds or rewards.ndim != 1
            or np.any(lengths < 1) or int(lengths.sum()) != len(rewards)):
        return f"its lengths {lengths.shape} do not split its {rewards.shape} rewards into {n_seeds} trajectories"
    if rewards.dtype.kind not in "iuf" or not np.isfinite(rewards).all():
        return "it holds rewards that are not finite numbers"
    return None


def _drop_damaged_chunks(jobs, partial: Path) -> None:
    """Delete the finished chunks of ``partial`` that are damaged (a disk error, an edit), each with a notice
    on stderr, so that they are collected again.  Only files of mcquad's chunk names, inside a directory
    marked as mcquad's partial collection, are ever deleted."""
    for job in jobs:
        path = Path(job[-1])
        if not path.is_file():
            continue
        why = _chunk_damage(path, len(job[2]))
        if why is not None:
            path.unlink()
            print(f"mcquad: discarded the damaged chunk {path.name!r} of {str(partial)!r} ({why}); "
                  "collecting its starts again", file=sys.stderr)


def chunk_for_memory(chunk_size: int, steps: int | None, workers: int = 1,
                     step_bytes: int = STEP_BYTES) -> int:
    """The starts per chunk: ``chunk_size``, fewer if ``workers`` rollouts of that many would not fit in memory.

    A rollout reserves ``step_bytes`` per (start, fine step) of its chunk, ``steps`` fine steps a start
    (None: unknown, taken as 1).  Chunks are streamed to disk and a
    start's rewards do not depend on the chunk it is in (batch invariance), so a smaller chunk changes
    nothing but the speed.  Raises InvalidArgument when not even one start per worker fits.
    """
    per_start = step_bytes * max(steps or 1, 1)
    check_memory(per_start * workers, f"a trajectory of {steps or 1:,} fine steps on each of {workers} workers",
                 "ask for a shorter horizon" + (", or fewer --jobs" if workers > 1 else ""))
    avail = available_memory()
    fit = chunk_size if avail is None else max(1, avail // (2 * per_start * workers))  # half: room to spare
    return int(min(chunk_size, fit))


def _cached(out: Path, spec: dict, force: bool) -> TrajectorySet | None:
    """The set at ``out`` if it is this very collection; None if ``out`` may be (re)written.

    ``out`` may be absent, an empty directory, or a set mcquad wrote: a different
    one is replaced only with ``force``, a damaged one (checksum, truncation) too.
    Anything else (a file, a directory of other files, a set of mcquad's holding
    files mcquad did not write) is never touched.
    """
    check_target(out)
    check_owned(out, "trajectory-set")
    if not out.exists() or is_empty_dir(out):
        return None
    try:
        existing = TrajectorySet.load(out)
    except DataError as e:
        if force:
            check_no_foreign(out, "trajectory-set")
            return None
        raise OutputExists(f"output {str(out)!r} holds a damaged trajectory set ({e}); "
                           "use --force to recollect it") from None
    if existing.meta.get("spec") == json.loads(json.dumps(spec)):
        return existing  # equal specs give identical sets: reused, force or not
    if not force:
        raise OutputExists(f"output {str(out)!r} already holds a different run (use --force to replace it)")
    check_no_foreign(out, "trajectory-set")
    return None


def _read_stamp(stamp: Path):
    """The spec recorded in ``OUT.partial/spec.json``; None if absent, ``...`` if unreadable or not a spec."""
    if not stamp.exists():
        return None
    try:
        old = json.loads(stamp.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return ...
    return old if isinstance(old, dict) else ...


def _partial_dir(out: Path, spec: dict, force: bool = False) -> Path:
    """``OUT.partial``, holding the finished chunks of this collection (those of another one are dropped).

    Only a directory marked as mcquad's partial collection is used or removed.  One whose
    ``spec.json`` is damaged (or missing beside chunks) cannot say whose its chunks are:
    refused with one line, and with ``force`` discarded with a notice on stderr.
    """
    partial = out.with_name(f"{out.name}.partial")
    check_owned(partial, "partial")  # a directory without mcquad's marker is never used or removed
    stamp = partial / "spec.json"
    if partial.is_dir() and not is_empty_dir(partial):
        old = _read_stamp(stamp)
        damaged = old is ... or (old is None and any(partial.glob("chunk-*.npz")))
        if damaged and not force:
            raise OutputExists(f"{str(partial)!r}, the unfinished collection of {str(out)!r}, has a damaged "
                               "spec.json; use --force to discard its chunks and collect again")
        if damaged:
            remove_own(partial, "partial")
            print(f"mcquad: discarded {str(partial)!r}: its spec.json was damaged", file=sys.stderr)
        elif old is not None and old != json.loads(json.dumps(spec)):
            remove_own(partial, "partial")  # left over from another collection
    partial.mkdir(exist_ok=True)
    mark(partial, "partial")
    tmp = partial / f".spec.json.tmp-{uuid.uuid4().hex[:8]}"
    tmp.write_text(json.dumps(spec))
    os.replace(tmp, stamp)  # read back on every resume: never half written
    return partial


def _collect(env_id: str, policy, n_starts: int, *, seed0: int = 0, horizon: int | None = None,
             env_kwargs: dict | None = None, out=None, force: bool = False, chunk_size: int | None = None,
             engine: str | None = None, n_jobs: int | None = None, address: str | None = None,
             dtype=None, progress: bool = True) -> TrajectorySet:
    """Collect ``n_starts`` reward trajectories of ``policy`` in ``env_id``.

    Parameters
    ----------
    env_id : an ``mcquad/...`` environment id, or any other registered Gymnasium id (simulated
        through :mod:`mcquad.envs.gymnasium_any`, rewards per step, ``dt`` the env's time step).
    policy : a policy name (see :func:`mcquad.policies.available`) or a callable
        (callables need ``engine="serial"`` unless picklable).
    n_starts : number of start states S (reset seeds ``seed0 .. seed0 + S - 1``).
    horizon : fine steps per trajectory (default: the env's own horizon).
    env_kwargs : keyword arguments of the env (e.g. ``{"refine": 100}``).
    out : directory to save the set to.  If it already holds a set with the
        same spec, that set is loaded and returned (a cache, whatever ``force``);
        a different or damaged set there raises :class:`OutputExists` unless
        ``force``.  A directory mcquad did not write, or a file, is refused
        whatever ``force`` (see :mod:`mcquad.outputs`).
    dtype : storage dtype of rewards (default: the env class's ``reward_dtype``, float64).

    Returns
    -------
    TrajectorySet with ``dt = 1.0`` (time in fine steps) unless the env class
    says otherwise (``trajectory_dt``); ``meta`` holds the spec.
    """
    _check_int("n_starts", n_starts, 1, MAX_STARTS)
    _check_int("seed0", seed0, 0, 2**63 - 1 - n_starts)  # every reset seed an int64
    if horizon is not None:
        _check_int("horizon", horizon, 1, MAX_HORIZON)
    env_kwargs = dict(env_kwargs or {})
    if "horizon" in env_kwargs:
        raise InvalidArgument("horizon is collect()'s own argument (fine steps), not an env kwarg")
    cls = env_class(env_id)
    resolve(policy)  # fail early on an unknown policy name
    fine_dt = cls.fine_dt(**env_kwargs)  # ... and on bad env kwargs, before any work starts
    steps = cls.trajectory_steps(horizon, **env_kwargs)  # ... and on a bad horizon
    spec = collection_spec(env_id, policy, n_starts, seed0=seed0, horizon=horizon, env_kwargs=env_kwargs)
    engine = engine or cls.default_engine
    workers = 1 if engine == "serial" else (n_jobs or default_jobs())
    chunk_size = chunk_for_memory(chunk_size or cls.default_chunk_size, steps, workers)
    seeds = np.arange(seed0, seed0 + n_starts, dtype=np.int64)
    chunks = [seeds[i:i + chunk_size] for i in range(0, n_starts, chunk_size)]
    partial = None
    if out is not None:
        out = Path(out)
        existing = _cached(out, spec, force)
        if existing is not None:
            return existing
        partial = _partial_dir(out, spec, force)
    jobs = [(env_id, policy, c.tolist(), horizon, env_kwargs,
             None if partial is None else str(partial / f"chunk-{k:05d}-{chunk_size}.npz"))
            for k, c in enumerate(chunks)]
    if partial is not None:
        _drop_damaged_chunks(jobs, partial)
    try:
        if engine == "serial":
            results = _serial_with_steps(jobs, steps, f"collect {env_id}", progress)
        else:
            results = run_jobs(_chunk_job, jobs, engine=engine, n_jobs=n_jobs, address=address,
                               progress=progress, desc=f"collect {env_id}")
    except BaseException:
        if partial is not None and not any(partial.glob("chunk-*[0-9].npz")):
            remove_own(partial, "partial", keep_foreign=True)  # nothing to resume from: leave nothing behind
        raise
    lengths = np.concatenate([_chunk_part(res, "lengths") for res in results])
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    dtype = dtype or cls.reward_dtype
    dt = cls.trajectory_dt(**env_kwargs)
    meta = {**spec, "spec": spec, "fine_dt_seconds": fine_dt, "policy": spec["policy"],
            "git_revision": git_revision()}
    if out is not None:
        # Streamed from the chunk files to rewards.npy: the peak is one chunk, not the set.
        write_set(out, (_chunk_part(res, "rewards") for res in results), offsets, seeds, dt=dt, meta=meta,
                  dtype=dtype, overwrite=True)
        remove_own(partial, "partial", keep_foreign=True)
        return TrajectorySet.load(out)
    check_memory(int(offsets[-1]) * np.dtype(dtype).itemsize, f"the {int(offsets[-1]):,} rewards collected",
                 "collect into a directory (out=...), which streams them to disk")
    rewards = np.empty(int(offsets[-1]), dtype=dtype)  # filled chunk by chunk, each freed once copied
    for k, res in enumerate(results):
        lo, hi = offsets[k * chunk_size], offsets[min((k + 1) * chunk_size, n_starts)]
        rewards[lo:hi] = _chunk_part(res, "rewards")
        results[k] = None
    return TrajectorySet(rewards, offsets, seeds, dt=dt, meta=meta)


@functools.wraps(_collect)
def collect(*args, **kwargs) -> TrajectorySet:
    out = kwargs.get("out")
    if out is None:
        return _collect(*args, **kwargs)
    # Two processes collecting into one output take turns (the second then finds the
    # finished set); without this one could delete the .partial chunks the other reads.
    out = check_target(out)
    with made_dirs(out.parent), lock(out, wait=True):
        return _collect(*args, **{**kwargs, "out": out})
