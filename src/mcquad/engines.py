"""Execution engines: run a list of independent jobs, results in input order.

A job is ``fn(item)`` for a picklable top-level ``fn`` and a small picklable
``item``.  Jobs that write results do so themselves, atomically, so that a rerun
can skip finished work whatever engine ran it.  Engines never change results:
all randomness is seeded per job from the job's own keys.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from .errors import InvalidArgument

ENGINES = ("serial", "joblib", "dask", "ray")


def default_jobs() -> int:
    """Number of workers used when none is given: the usable cores."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _progress(total: int, desc: str, progress: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, leave=False, dynamic_ncols=True)


def run_jobs(fn: Callable, items: Sequence, *, engine: str = "joblib", n_jobs: int | None = None,
             address: str | None = None, progress: bool = True, desc: str = "jobs") -> list:
    """Run ``fn(item)`` for every item and return the results in input order.

    Parameters
    ----------
    engine : ``"serial"``, ``"joblib"`` (default, local processes), ``"dask"`` or ``"ray"``.
    n_jobs : workers (default: the usable cores); ignored by ``serial``.
    address : scheduler address for ``dask`` / ``ray`` to join an existing
        cluster; otherwise a local one with ``n_jobs`` workers is started.
    """
    items = list(items)
    if engine not in ENGINES:
        raise InvalidArgument(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    if n_jobs is not None and n_jobs < 1:
        raise InvalidArgument(f"jobs must be >= 1, got {n_jobs}")
    n_jobs = n_jobs or default_jobs()
    if engine == "serial" or (engine == "joblib" and (n_jobs == 1 or len(items) <= 1)):
        out = []
        with _progress(len(items), desc, progress) as bar:
            for it in items:
                out.append(fn(it))
                bar.update()
        return out
    if engine == "joblib":
        from joblib import Parallel, delayed

        out = [None] * len(items)
        with _progress(len(items), desc, progress) as bar:
            par = Parallel(n_jobs=min(n_jobs, len(items)), return_as="generator")
            for i, res in enumerate(par(delayed(fn)(it) for it in items)):
                out[i] = res
                bar.update()
        return out
    from . import cluster  # dask / ray live apart: they are optional dependencies

    return cluster.run_jobs(fn, items, engine=engine, n_jobs=n_jobs, address=address,
                            progress=progress, desc=desc)
