"""Memory a command would need, checked before it is allocated.

Large arrays are reserved lazily by the kernel: an allocation beyond what the machine holds
often succeeds and is then filled page by page until the kernel kills the process (or another
one).  So every allocation that grows with a user's argument (a budget, a number of trials,
a trajectory length, a file's declared size) is estimated first and refused in one line.
"""

from __future__ import annotations

import os

from .errors import InvalidArgument


def available_memory() -> int | None:
    """Bytes this process may still allocate: the kernel's ``MemAvailable``, capped by ``RLIMIT_AS``
    headroom when one is set; None where neither can be read."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft not in (resource.RLIM_INFINITY, -1):
            with open("/proc/self/statm") as f:
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            avail = min(avail, soft - used) if avail is not None else soft - used
    except (OSError, ValueError, ImportError):
        pass
    return avail


def check_memory(nbytes: float, what: str, advice: str) -> None:
    """Raise InvalidArgument, before anything is allocated, if ``what`` needs more than the memory
    available (:func:`available_memory`); ``advice`` says what to ask for instead."""
    avail = available_memory()
    if avail is not None and nbytes > avail:
        raise InvalidArgument(f"{what} needs about {_gb(nbytes)} of memory; {_gb(max(avail, 0))} is available "
                              f"({advice})")


def _gb(n: float) -> str:
    return f"{n / 2**30:,.1f} GB" if n >= 2**30 else f"{n / 2**20:,.0f} MB"
