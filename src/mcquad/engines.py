"""Execution engines: run a list of independent jobs, results in input order.

A job is ``fn(item)`` for a picklable top-level ``fn`` and a small picklable
``item``.  Jobs that write results do so themselves, atomically, so that a rerun
can skip finished work whatever engine ran it.  Engines never change results:
all randomness is seeded per job from the job's own keys.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence

from .errors import InvalidArgument
from .memory import check_memory
from .progress import progress_bar

ENGINES = ("serial", "joblib", "dask", "ray")
WORKER_BYTES = 200 * 2**20  # what a local worker process holds once it has imported mcquad and NumPy


def default_jobs() -> int:
    """Number of workers used when none is given: the usable cores."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_GUARDED: set[int] = set()  # the dispatcher pids this worker process already dies with


def _die_with(parent: int) -> None:
    """Make this worker process die as soon as its dispatcher ``parent`` does (Linux: PR_SET_PDEATHSIG).

    Without it, a joblib/loky worker whose parent was SIGKILLed keeps running its
    job and writing results.  Only a direct child of ``parent`` arms the signal,
    so jobs run in the dispatching process itself (or on another machine) are
    left alone.  Elsewhere than Linux this is a no-op.  (The kernel sends the
    signal when the *thread* that started the worker ends; loky starts workers
    from the dispatching thread or its pool's manager thread, which live as
    long as the pool.)
    """
    if parent in _GUARDED or os.getppid() != parent or not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
        _GUARDED.add(parent)
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def _worker_start(parent: int) -> None:
    """A pool worker's initializer: die with the dispatcher ``parent``, or now if it is already gone.

    A pool's workers are direct children of the dispatching process, so a
    worker whose parent is not ``parent`` any more was orphaned while it
    started (the run was killed while its pool started): it exits at once
    instead of waiting minutes for work, holding the run's output streams open.
    """
    if os.getppid() != parent:
        os._exit(1)
    _die_with(parent)


def _guarded(fn: Callable, parent: int, item):
    """``fn(item)`` in a worker that dies with the process ``parent`` that dispatched it."""
    _die_with(parent)
    return fn(item)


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
    if address is not None and engine in ("serial", "joblib"):
        raise InvalidArgument(f"--address is for the dask and ray engines; engine {engine!r} "
                              "runs on this machine")
    n_jobs = n_jobs or default_jobs()
    if engine == "serial" or (engine == "joblib" and (n_jobs == 1 or len(items) <= 1)):
        out = []
        with progress_bar(len(items), desc, progress) as bar:
            for it in items:
                out.append(fn(it))
                bar.update()
        return out
    if engine == "joblib":
        from joblib import Parallel, delayed, parallel_config

        workers = min(n_jobs, len(items))
        check_memory(WORKER_BYTES * workers, f"{workers:,} worker processes (--jobs {n_jobs:,})",
                     "ask for fewer --jobs")
        out = [None] * len(items)
        parent = os.getpid()
        # Each worker arms its parent-death signal as it starts (the pool's initializer), not only when
        # it receives a job: a run killed while its pool starts leaves no worker behind either.
        with progress_bar(len(items), desc, progress) as bar, \
                parallel_config(backend="loky", initializer=_worker_start, initargs=(parent,)):
            par = Parallel(n_jobs=workers, return_as="generator")
            for i, res in enumerate(par(delayed(_guarded)(fn, parent, it) for it in items)):
                out[i] = res
                bar.update()
        return out
    from . import cluster  # dask / ray live apart: they are optional dependencies

    return cluster.run_jobs(fn, items, engine=engine, n_jobs=n_jobs, address=address,
                            progress=progress, desc=desc)
