"""Batched rollouts -> TrajectorySet.

Start state ``s`` is the state after ``env.reset(seed=seed0 + s)``.  Seeds are
split into chunks, each chunk is one job run by the env class's batched
simulator (``rollout_batch``), and each finished chunk is written atomically
to ``<out>.partial/`` so an interrupted collection resumes where it stopped.
"""

from __future__ import annotations

import fcntl
import functools
import inspect
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np

from .engines import run_jobs
from .envs import env_class
from .errors import DataError, InvalidArgument, OutputExists
from .policies import fingerprint, resolve
from .trajectories import TrajectorySet, write_set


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
    kw = {} if on_steps is None else {"on_steps": on_steps}
    rewards = cls.rollout_batch(np.asarray(seeds), resolve(policy), horizon=horizon, **kw, **env_kwargs)
    lengths = np.array([len(r) for r in rewards], dtype=np.int64)
    flat = np.concatenate(rewards) if rewards else np.zeros(0)
    if path is None:
        return lengths, flat
    tmp = Path(path).with_suffix(".tmp.npz")
    np.savez(tmp, lengths=lengths, rewards=flat)
    tmp.replace(path)
    return path


def _serial_with_steps(jobs, horizon: int, desc: str, progress: bool) -> list:
    """Run the chunks in this process under one bar of (start, fine step) pairs, i.e. in steps/s."""
    from tqdm.auto import tqdm

    def on_disk(job):
        return job[-1] is not None and Path(job[-1]).is_file()

    out = []
    n = horizon or 0  # an env without a horizon: a bar without a total
    with tqdm(total=n * sum(len(job[2]) for job in jobs) or None, unit="step", unit_scale=True, desc=desc,
              initial=n * sum(len(job[2]) for job in jobs if on_disk(job)),  # resumed: not in the rate
              disable=not progress, leave=False, dynamic_ncols=True, smoothing=0.05) as bar:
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
        raise DataError(f"partial chunk {res!r} is corrupt ({e}); delete it to recollect it") from None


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
        same spec, that set is loaded and returned (a cache); a different set
        there raises :class:`OutputExists` unless ``force``.
    dtype : storage dtype of rewards (default: the env class's ``reward_dtype``, float64).

    Returns
    -------
    TrajectorySet with ``dt = 1.0`` (time in fine steps) unless the env class
    says otherwise (``trajectory_dt``); ``meta`` holds the spec.
    """
    if not isinstance(n_starts, (int, np.integer)) or n_starts < 1:
        raise InvalidArgument(f"n_starts must be a positive integer, got {n_starts!r}")
    if horizon is not None and (not isinstance(horizon, (int, np.integer)) or horizon < 1):
        raise InvalidArgument(f"horizon must be a positive integer, got {horizon!r}")
    env_kwargs = dict(env_kwargs or {})
    if "horizon" in env_kwargs:
        raise InvalidArgument("horizon is collect()'s own argument (fine steps), not an env kwarg")
    cls = env_class(env_id)
    resolve(policy)  # fail early on an unknown policy name
    fine_dt = cls.fine_dt(**env_kwargs)  # ... and on bad env kwargs, before any work starts
    spec = collection_spec(env_id, policy, n_starts, seed0=seed0, horizon=horizon, env_kwargs=env_kwargs)
    out = Path(out) if out is not None else None
    if out is not None and out.exists():
        try:
            existing = TrajectorySet.load(out)
        except DataError:
            existing = None
        if existing is not None and existing.meta.get("spec") == json.loads(json.dumps(spec)) and not force:
            return existing
        if not force:
            raise OutputExists(f"output {str(out)!r} already holds a different run (use --force to replace it)")
    engine = engine or getattr(cls, "default_engine", "joblib")
    chunk_size = chunk_size or getattr(cls, "default_chunk_size", 100)
    seeds = np.arange(seed0, seed0 + n_starts, dtype=np.int64)
    chunks = [seeds[i:i + chunk_size] for i in range(0, n_starts, chunk_size)]
    partial = None
    if out is not None:
        partial = out.with_name(f"{out.name}.partial")
        partial.mkdir(parents=True, exist_ok=True)
        stamp = partial / "spec.json"
        if stamp.is_file() and json.loads(stamp.read_text()) != json.loads(json.dumps(spec)):
            shutil.rmtree(partial)  # left over from another collection
            partial.mkdir(parents=True)
        stamp.write_text(json.dumps(spec))
    jobs = [(env_id, policy, c.tolist(), horizon, env_kwargs,
             None if partial is None else str(partial / f"chunk-{k:05d}-{chunk_size}.npz"))
            for k, c in enumerate(chunks)]
    if engine == "serial" and "on_steps" in inspect.signature(cls.rollout_batch).parameters:
        results = _serial_with_steps(jobs, horizon or cls.horizon, f"collect {env_id}", progress)
    else:
        results = run_jobs(_chunk_job, jobs, engine=engine, n_jobs=n_jobs, address=address,
                           progress=progress, desc=f"collect {env_id}")
    lengths = np.concatenate([_chunk_part(res, "lengths") for res in results])
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    dtype = dtype or getattr(cls, "reward_dtype", np.float64)
    dt = getattr(cls, "trajectory_dt", lambda **kw: 1.0)(**env_kwargs)
    meta = {**spec, "spec": spec, "fine_dt_seconds": fine_dt, "policy": spec["policy"]}
    if out is not None:
        # Streamed from the chunk files to rewards.npy: the peak is one chunk, not the set.
        write_set(out, (_chunk_part(res, "rewards") for res in results), offsets, seeds, dt=dt, meta=meta,
                  dtype=dtype, overwrite=True)
        shutil.rmtree(partial, ignore_errors=True)
        return TrajectorySet.load(out)
    rewards = np.empty(int(offsets[-1]), dtype=dtype)  # filled chunk by chunk, each freed once copied
    for k, res in enumerate(results):
        rewards[offsets[k * chunk_size]:offsets[min((k + 1) * chunk_size, n_starts)]] = _chunk_part(res, "rewards")
        results[k] = None
    return TrajectorySet(rewards, offsets, seeds, dt=dt, meta=meta)


@functools.wraps(_collect)
def collect(*args, **kwargs) -> TrajectorySet:
    out = kwargs.get("out")
    if out is None:
        return _collect(*args, **kwargs)
    # Two processes collecting into one output take turns (the second then finds the
    # finished set); without this one could delete the .partial chunks the other reads.
    lock = Path(out).with_name(f".{Path(out).name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        return _collect(*args, **kwargs)
