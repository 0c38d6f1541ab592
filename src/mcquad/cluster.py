"""Dask and Ray engines for :func:`mcquad.engines.run_jobs` (optional dependencies).

Both run the same picklable ``fn(item)`` jobs as joblib and return results in
input order, so results never depend on the engine.  With ``address`` they join
an existing cluster (a Dask scheduler ``tcp://host:port`` or a Ray cluster
``host:port`` / ``"auto"``) and leave it running; an address where nothing
listens, or where something other than a scheduler or cluster answers, is one
line within seconds (:func:`check_reachable`, :func:`check_speaks`); without it they start a local
cluster of ``n_jobs`` single-threaded worker processes and shut it down after.
Jobs write their own results atomically, so for resuming it does not matter
which worker (or which machine) ran a job; on a real cluster the output
directory must be on a filesystem every worker sees.
"""

from __future__ import annotations

import logging
import socket
import time
import warnings
from collections.abc import Callable, Sequence

from .errors import InvalidArgument
from .progress import progress_bar


def _missing(engine: str, e: ImportError) -> InvalidArgument:
    return InvalidArgument(f"engine {engine!r} needs {e.name or engine}: pip install \"mcquad[{engine}]\"")


def _hostport(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``[scheme://]host:port``; None for other forms (``"auto"``, a scheduler file)."""
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def check_reachable(address: str, what: str, timeout: float = 5.0) -> None:
    """Raise InvalidArgument within ``timeout`` seconds unless a TCP connection to ``address`` opens.

    ``address`` is ``[scheme://]host:port`` (``tcp://``, ``ray://``, ...); other
    forms (``"auto"``, a scheduler file) are left to the engine.  Ray retries an
    unreachable address for minutes, so it is checked here first.
    """
    hp = _hostport(address)
    if hp is None:
        return
    try:
        with socket.create_connection(hp, timeout=timeout):
            pass
    except (OSError, OverflowError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e) or type(e).__name__
        raise InvalidArgument(f"cannot reach the {what} at address {address!r}: {reason}") from None


# An HTTP/2 client preface and an empty SETTINGS frame: a gRPC server (Ray's GCS and its client
# server) answers with a SETTINGS frame of its own (frame type 4) before anything else.
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _read(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        sock.settimeout(left)
        try:
            chunk = sock.recv(n - len(data))
        except (TimeoutError, OSError):
            break
        if not chunk:
            break
        data += chunk
    return data


def check_speaks(address: str, engine: str, timeout: float = 5.0) -> None:
    """Raise InvalidArgument within ``timeout`` seconds unless what answers at ``address`` speaks ``engine``'s
    protocol: a Dask scheduler sends its handshake (a frame naming ``compression`` and
    ``pickle-protocol``) as soon as a connection opens; a Ray GCS or client server is gRPC and
    answers an HTTP/2 preface with a SETTINGS frame.  Anything else on the port (a web server, a
    database, a silent listener) would leave Dask or Ray waiting for minutes, so it is refused here.
    Addresses that are not ``host:port`` (``"auto"``, a scheduler file, ``tls://``) are left to the engine.
    """
    hp = _hostport(address)
    if hp is None or address.startswith(("tls://", "ucx://", "inproc://", "ws://", "wss://")):
        return
    what = "Dask scheduler" if engine == "dask" else "Ray cluster"
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection(hp, timeout=timeout) as sock:
            if engine == "ray":
                sock.sendall(_H2_PREFACE)
                head = _read(sock, 9, deadline)
                ok = len(head) == 9 and head[3] == 0x04
            else:
                head = _read(sock, 8, deadline)
                size = int.from_bytes(head, "little") if len(head) == 8 else 0
                body = _read(sock, min(size, 1 << 16), deadline) if 0 < size <= 1 << 20 else b""
                ok = b"compression" in body and b"pickle-protocol" in body
    except (OSError, OverflowError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e) or type(e).__name__
        raise InvalidArgument(f"cannot reach the {what} at address {address!r}: {reason}") from None
    if not ok:
        raise InvalidArgument(f"the server at address {address!r} does not answer as a {what} within "
                              f"{timeout:g} s (something else listens on that port?)")


def check_address(engine: str, address: str | None, timeout: float = 5.0) -> None:
    """Refuse, within ``2 * timeout`` seconds and before Dask or Ray is even imported, an ``address`` where
    nothing listens or where something else than ``engine``'s scheduler or cluster answers."""
    if not address or engine not in ("dask", "ray"):
        return
    what = "Dask scheduler" if engine == "dask" else "Ray cluster"
    check_reachable(address, what, timeout)
    check_speaks(address, engine, timeout)


def run_jobs(fn: Callable, items: Sequence, *, engine: str, n_jobs: int, address: str | None = None,
             progress: bool = True, desc: str = "jobs") -> list:
    """Run ``fn(item)`` for every item on Dask or Ray; the results in input order."""
    items = list(items)
    check_address(engine, address)
    if engine == "dask":
        return _run_dask(fn, items, n_jobs, address, progress, desc)
    if engine == "ray":
        return _run_ray(fn, items, n_jobs, address, progress, desc)
    raise InvalidArgument(f"unknown cluster engine {engine!r}; choose dask or ray")


def _run_dask(fn, items, n_jobs, address, progress, desc) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        raise _missing("dask", e) from None
    cluster = None
    try:
        if address:
            try:
                client = Client(address, timeout="20s")
            except (OSError, TimeoutError) as e:
                raise InvalidArgument(f"cannot reach the Dask scheduler at address {address!r}: {e}") \
                    from None
        else:
            # processes, one thread each: the jobs hold the GIL (NumPy/Numba loops)
            cluster = LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")  # any free port, no clash
            client = Client(cluster)
        with client:
            # pure=False: equal items must still each run (they are cheap to tell apart anyway)
            futures = client.map(fn, items, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            out = [None] * len(items)
            with progress_bar(len(items), desc, progress) as bar:
                for fut in as_completed(futures):
                    out[index[fut.key]] = fut.result()  # re-raises a job's exception here
                    bar.update()
            return out
    finally:
        if cluster is not None:
            cluster.close()


def _call(fn, item):
    return fn(item)


def _run_ray(fn, items, n_jobs, address, progress, desc) -> list:
    try:
        import ray
    except ImportError as e:
        raise _missing("ray", e) from None
    started = False
    if not ray.is_initialized():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if address:
                try:
                    ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
                except ConnectionError as e:
                    raise InvalidArgument(f"cannot reach the Ray cluster at address {address!r}: {e}") \
                        from None
            else:
                ray.init(num_cpus=n_jobs, include_dashboard=False, log_to_driver=False,
                         logging_level=logging.WARNING)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_call)  # _call: fn may be a builtin or a partial
        fn_ref = ray.put(fn)
        refs = [task.remote(fn_ref, it) for it in items]
        index = {r: i for i, r in enumerate(refs)}
        out = [None] * len(items)
        pending = list(refs)
        with progress_bar(len(items), desc, progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for r in done:
                    try:
                        out[index[r]] = ray.get(r)
                    except ray.exceptions.RayTaskError as e:
                        raise e.as_instanceof_cause() from None  # the job's own exception type
                    bar.update()
        return out
    finally:
        if started:
            ray.shutdown()
