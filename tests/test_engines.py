"""Engines give bit-identical results: serial, joblib (2 workers), Dask (2-worker local cluster), Ray.

Also the cluster example of docs/tutorials/cluster.md, run for real on 127.0.0.1: a ``dask
scheduler`` and a ``dask worker`` in subprocesses, and ``mcquad sweep
--engine dask --address tcp://127.0.0.1:PORT`` joining them.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcquad.collect import collect
from mcquad.engines import run_jobs
from mcquad.errors import DataError, InvalidArgument
from mcquad.experiments.runner import run_sweep
from mcquad.experiments.spec import load_spec
from mcquad.testing.specs import cartpole_sweep
from mcquad.trajectories import TrajectorySet

BIN = Path(sys.executable).parent

TINY = cartpole_sweep("tiny", seed=3, trials=5, n_starts=6, budget_base=200, refine=3, budget_multipliers=[1, 4],
                      methods=[{"name": "uniform", "values": [1, 4, 16]}, {"name": "adaptive", "values": [0, 0.5, 8]}])

COLLECT = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=7,
               env_kwargs={"refine": 2}, chunk_size=2, progress=False)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def serial_results(tiny, tmp_path_factory) -> pd.DataFrame:
    out = tmp_path_factory.mktemp("serial")
    return run_sweep(load_spec(tiny), out, engine="serial", progress=False)


@pytest.fixture(scope="module")
def serial_set():
    return collect(**COLLECT, engine="serial")


@pytest.fixture(scope="module")
def ray_local():
    # one local Ray instance per module: it costs seconds and ~440 MB to start
    ray = pytest.importorskip("ray")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    yield ray
    ray.shutdown()


def _same_set(a, b):
    assert a.rewards.dtype == b.rewards.dtype
    assert a.rewards.tobytes() == b.rewards.tobytes()
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.seeds, b.seeds)


def _same_results(a: pd.DataFrame, b: pd.DataFrame):
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a["estimate"].to_numpy().tobytes() == b["estimate"].to_numpy().tobytes()


# -- collection ---------------------------------------------------------------------------------

def test_collect_joblib_two_workers_bit_identical(serial_set):
    _same_set(collect(**COLLECT, engine="joblib", n_jobs=2), serial_set)


def test_collect_dask_local_cluster_bit_identical(serial_set):
    pytest.importorskip("distributed")
    _same_set(collect(**COLLECT, engine="dask", n_jobs=2), serial_set)  # starts and stops its own cluster


def test_collect_ray_bit_identical(serial_set, ray_local):
    _same_set(collect(**COLLECT, engine="ray", n_jobs=2), serial_set)


# -- sweeps ---------------------------------------------------------------------------------------

def test_sweep_joblib_two_workers_bit_identical(tiny, serial_results, tmp_path):
    _same_results(run_sweep(load_spec(tiny), tmp_path, engine="joblib", n_jobs=2, progress=False),
                  serial_results)


def test_sweep_dask_bit_identical(tiny, serial_results, dask_address, tmp_path):
    _same_results(run_sweep(load_spec(tiny), tmp_path, engine="dask", address=dask_address, progress=False),
                  serial_results)


def test_sweep_ray_bit_identical(tiny, serial_results, ray_local, tmp_path):
    _same_results(run_sweep(load_spec(tiny), tmp_path, engine="ray", n_jobs=2, progress=False), serial_results)


# -- the engines themselves ------------------------------------------------------------------------

def test_dask_order_and_job_errors(dask_address):
    items = list(range(20))[::-1]
    assert run_jobs(abs, [-i for i in items], engine="dask", address=dask_address, progress=False) == items
    with pytest.raises(DataError, match="no trajectory set"):  # the job's own error type, from a worker
        run_jobs(TrajectorySet.load, ["/nonexistent"], engine="dask", address=dask_address, progress=False)


def test_ray_order_and_job_errors(ray_local):
    items = list(range(20))[::-1]
    assert run_jobs(abs, [-i for i in items], engine="ray", progress=False) == items
    with pytest.raises(DataError, match="no trajectory set"):
        run_jobs(TrajectorySet.load, ["/nonexistent"], engine="ray", progress=False)
    assert ray_local.is_initialized()  # an instance it did not start is left running


@pytest.mark.parametrize("engine, module", [("dask", "distributed"), ("ray", "ray")])
def test_missing_engine_package_is_one_clear_error(engine, module, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)  # makes "import module" fail
    with pytest.raises(InvalidArgument, match=rf'pip install "mcquad\[{engine}\]"'):
        run_jobs(abs, [1, 2], engine=engine, n_jobs=2, progress=False)


# -- the cluster tutorial's example, for real on localhost ---------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


@pytest.fixture(scope="module")
def dask_address(tmp_path_factory):
    """The cluster tutorial's cluster: ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1."""
    pytest.importorskip("distributed")
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp / "cluster.log", "w")
    procs = []
    try:
        procs.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], stdout=log, stderr=log, start_new_session=True))
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1",
                                       "--no-dashboard", "--local-directory", str(tmp / "worker")],
                                      stdout=log, stderr=log, start_new_session=True))
        deadline = time.monotonic() + 60
        while True:  # jobs must really run on these workers, so wait for both of them
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=max(1, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()


def test_readme_cluster_example_mcquad_sweep_joins_dask_scheduler(tiny, serial_results, dask_address, tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([str(BIN / "mcquad"), "sweep", str(tiny), "--out", str(out), "--engine", "dask",
                        "--address", dask_address, "--quiet"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert "results:" in r.stdout
    _same_results(pd.read_parquet(out / "results.parquet"), serial_results)


# -- failing fast, and leaving no orphans ------------------------------------------------------------

@pytest.mark.parametrize("engine, module", [("ray", "ray"), ("dask", "distributed")])
def test_unreachable_address_is_one_line_within_seconds(engine, module, tmp_path):
    pytest.importorskip(module)
    port = _free_port()  # bound, then closed: nothing listens there
    address = f"127.0.0.1:{port}" if engine == "ray" else f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "mcquad"), "collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop",
                        "--n-starts", "2", "--refine", "2", "--engine", engine, "--address", address,
                        "--quiet", "--out", str(tmp_path / "set")],
                       capture_output=True, text=True, timeout=120)
    assert time.monotonic() - t0 < 60
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "cannot reach" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []  # no set.partial left behind


def test_address_without_a_cluster_engine_is_refused(tmp_path, capsys):
    from mcquad.cli import main

    assert main(["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2",
                 "--engine", "joblib", "--address", "127.0.0.1:6379", "--out", str(tmp_path / "s")]) == 2
    assert "--address is for --engine dask or ray" in capsys.readouterr().err
    with pytest.raises(InvalidArgument, match="address"):
        run_jobs(abs, [1], engine="serial", address="127.0.0.1:6379")
    assert list(tmp_path.iterdir()) == []


PARENT = """
import sys, time
from pathlib import Path
from mcquad.engines import run_jobs
from tests_worker_job import job

run_jobs(job, [sys.argv[1] + f"/{i}" for i in range(2)], engine="joblib", n_jobs=2, progress=False)
"""

WORKER_JOB = """
import os, time
from pathlib import Path


def job(path):
    Path(path + ".pid").write_text(str(os.getpid()))
    for k in range(600):  # a long job that keeps writing, as a collection chunk does
        Path(f"{path}.{k}").write_text("x")
        time.sleep(0.1)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is dead already
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux-only")
def test_joblib_workers_die_with_their_sigkilled_parent(tmp_path):
    (tmp_path / "tests_worker_job.py").write_text(WORKER_JOB)
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    proc = subprocess.Popen([sys.executable, "-c", PARENT, str(out)], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("*.pid"))) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.1)
        pids = [int(p.read_text()) for p in out.glob("*.pid")]
        assert proc.pid not in pids  # they are worker processes
        proc.kill()  # SIGKILL: no cleanup handler runs in the parent
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids), "workers outlived their parent"
        n = len(list(out.iterdir()))
        time.sleep(1)
        assert len(list(out.iterdir())) == n  # and nothing is written any more
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in out.glob("*.pid"):
            try:
                os.kill(int(p.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass


def _listener(reply: bytes | None):
    """A TCP server on a free port that accepts and then says ``reply`` (or nothing): not a cluster."""
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if reply:
                c.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return srv, conns


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n"])
@pytest.mark.parametrize("engine", ["ray", "dask"])
def test_an_address_where_no_cluster_answers_is_one_line_within_seconds(engine, reply, tmp_path, capsys):
    """Whatever answers on the port (a silent listener, a web server), Dask and Ray would wait for minutes."""
    from mcquad.cli import main

    srv, conns = _listener(reply)
    port = srv.getsockname()[1]
    address = f"127.0.0.1:{port}" if engine == "ray" else f"tcp://127.0.0.1:{port}"
    try:
        t0 = time.monotonic()
        assert main(["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2",
                     "--engine", engine, "--address", address, "--quiet", "--out", str(tmp_path / "set")]) == 2
        assert time.monotonic() - t0 < 15  # the stated bound: 5 s to connect, 5 s for the answer
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "does not answer as a" in err, err
        assert list(tmp_path.iterdir()) == []  # refused before anything was written
        with pytest.raises(InvalidArgument, match="does not answer"):
            run_jobs(abs, [1], engine=engine, address=address)
    finally:
        srv.close()
        for c in conns:
            c.close()


POOL_PARENT = """
import time
from mcquad.engines import run_jobs

run_jobs(time.sleep, [60, 60], engine="joblib", n_jobs=2, progress=False)
"""


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except OSError:
                pass
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux-only")
def test_no_worker_outlives_a_run_killed_while_its_pool_starts(tmp_path):
    """Killed before any worker got a job, the run leaves no process holding its output streams open."""
    import threading

    proc = subprocess.Popen([sys.executable, "-c", POOL_PARENT], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=tmp_path)
    kids = []
    try:
        deadline = time.monotonic() + 120
        while not kids:  # the pool is starting: its first process exists, no job has run
            assert proc.poll() is None and time.monotonic() < deadline
            kids = _children(proc.pid)
            time.sleep(0.01)
        proc.kill()
        proc.wait(timeout=10)
        closed = threading.Event()
        threading.Thread(target=lambda: (proc.stderr.read(), closed.set()), daemon=True).start()
        # the workers' start-up (seconds; more on a loaded machine) bounds it, not loky's 300 s idle timeout
        assert closed.wait(90), "a process of the killed run still holds its stderr open"
        time.sleep(1)
        assert not any(_alive(k) for k in kids)
    finally:
        for k in kids + _children(proc.pid):
            try:
                os.kill(k, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_more_local_workers_than_memory_holds_are_refused_before_starting(monkeypatch):
    """--jobs 4096 on a small machine started thousands of processes of ~200 MB each."""
    from mcquad import memory
    from mcquad.engines import run_jobs
    from mcquad.errors import InvalidArgument

    monkeypatch.setattr(memory, "available_memory", lambda: 2**30)  # 1 GB to spare
    with pytest.raises(InvalidArgument, match=r"64 worker processes \(--jobs 4,096\) needs about 12\.5 GB"):
        run_jobs(abs, list(range(-64, 0)), engine="joblib", n_jobs=4096, progress=False)
    assert run_jobs(abs, [-1, -2], engine="joblib", n_jobs=2, progress=False) == [1, 2]
