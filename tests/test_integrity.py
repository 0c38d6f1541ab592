"""Data integrity: damaged sets are a DataError, other runs are never overwritten without force,
and two processes writing one output cannot corrupt it."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcquad.cli import main
from mcquad.collect import collect
from mcquad.errors import DataError, OutputExists
from mcquad.experiments.runner import locked, run_sweep
from mcquad.experiments.spec import load_spec
from mcquad.trajectories import FORMAT_VERSION, TrajectorySet

MCQUAD = str(Path(sys.executable).parent / "mcquad")

TINY = """
name = "tiny"
seed = 3
trials = 4
budget_multipliers = [1, 4]

[[env]]
id = "mcquad/CartPole-v0"
label = "CartPole"
policy = "cartpole/drop"
n_starts = 5
budget_base = 200
env_kwargs = { refine = %d }

[[method]]
name = "uniform"
values = [1, 4, 16]
"""

SMALL = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=4, env_kwargs={"refine": 2},
             chunk_size=2, engine="serial", progress=False)


@pytest.fixture
def saved(tmp_path) -> Path:
    rng = np.random.default_rng(0)
    ts = TrajectorySet.from_list([rng.normal(size=n) for n in (5, 1, 17, 3)], dt=0.5, meta={"env_id": "x"})
    return ts.save(tmp_path / "set")


def _meta(path: Path) -> dict:
    return json.loads((path / "meta.json").read_text())


def _rewrite_array(path: Path, name: str, arr) -> None:
    """Replace one array and fix its checksum, so only the content itself is wrong."""
    np.save(path / f"{name}.npy", arr, allow_pickle=True)
    meta = _meta(path)
    meta["sha256"][name] = hashlib.sha256((path / f"{name}.npy").read_bytes()).hexdigest()
    (path / "meta.json").write_text(json.dumps(meta))


# -- damaged sets -------------------------------------------------------------------------------

@pytest.mark.parametrize("verify", [True, False])
def test_truncated_array_is_a_data_error(saved, verify):
    f = saved / "rewards.npy"
    f.write_bytes(f.read_bytes()[:-9])
    with pytest.raises(DataError, match="rewards.npy"):
        TrajectorySet.load(saved, verify=verify)


def test_flipped_byte_fails_the_checksum(saved):
    f = saved / "offsets.npy"
    data = bytearray(f.read_bytes())
    data[-3] ^= 0x01
    f.write_bytes(bytes(data))
    with pytest.raises(DataError, match="checksum mismatch"):
        TrajectorySet.load(saved)


def test_wrong_format_version(saved):
    meta = _meta(saved)
    meta["format_version"] = FORMAT_VERSION + 1
    (saved / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="format version"):
        TrajectorySet.load(saved)


@pytest.mark.parametrize("text, match", [("{not json", "corrupt"), ('{"format": "other"}', "not a trajectory set"),
                                         ("[1, 2]", "not a trajectory set"), ("", "corrupt")])
def test_bad_meta_json(saved, text, match):
    (saved / "meta.json").write_text(text)
    with pytest.raises(DataError, match=match):
        TrajectorySet.load(saved)


def test_missing_pieces(saved, tmp_path):
    (saved / "seeds.npy").unlink()
    with pytest.raises(DataError, match="missing seeds.npy"):
        TrajectorySet.load(saved)
    (saved / "meta.json").unlink()
    with pytest.raises(DataError, match="no meta.json"):
        TrajectorySet.load(saved)
    with pytest.raises(DataError, match="no trajectory set"):
        TrajectorySet.load(tmp_path / "nowhere")


def test_inconsistent_arrays_with_valid_checksums(saved):
    _rewrite_array(saved, "offsets", np.array([0, 5, 3, 23, 26], dtype=np.int64))
    with pytest.raises(DataError, match="inconsistent"):
        TrajectorySet.load(saved)


def test_pickled_array_is_refused_not_unpickled(saved):
    _rewrite_array(saved, "seeds", np.array([{"a": 1}] * 4, dtype=object))
    with pytest.raises(DataError, match="seeds.npy"):
        TrajectorySet.load(saved)


def test_corrupt_partial_chunk_is_a_data_error(tmp_path):
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    partial.mkdir()
    from mcquad.collect import collection_spec

    spec = collection_spec(SMALL["env_id"], SMALL["policy"], SMALL["n_starts"], env_kwargs=SMALL["env_kwargs"])
    (partial / "spec.json").write_text(json.dumps(spec))
    (partial / "chunk-00000-2.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(DataError, match="chunk-00000-2.npz"):
        collect(**SMALL, out=out)


# -- a different run is never overwritten without force ------------------------------------------

def test_collect_into_output_of_another_spec(tmp_path):
    out = tmp_path / "set"
    first = collect(**SMALL, out=out)
    again = collect(**SMALL, out=out)  # same spec: the saved set is reused
    assert again.meta["created_at"] == first.meta["created_at"]
    other = {**SMALL, "n_starts": 3}
    with pytest.raises(OutputExists, match="different run"):
        collect(**other, out=out)
    assert TrajectorySet.load(out).meta["created_at"] == first.meta["created_at"]
    assert len(collect(**other, out=out, force=True)) == 3
    assert len(TrajectorySet.load(out)) == 3


def test_collect_cli_refuses_another_run_with_one_line(tmp_path):
    out = tmp_path / "set"
    collect(**SMALL, out=out)
    before = _meta(out)
    r = subprocess.run([MCQUAD, "collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "3",
                        "--refine", "2", "--quiet", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "already holds a different run" in r.stderr and "--force" in r.stderr
    assert _meta(out) == before


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    d = tmp_path_factory.mktemp("specs")
    a, b = d / "a.toml", d / "b.toml"
    a.write_text(TINY % 2)
    b.write_text(TINY % 3)
    return a, b


@pytest.fixture(scope="module")
def run_a(specs, tmp_path_factory):
    """A finished sweep of spec a: (its directory, its results); copy the directory before changing it."""
    out = tmp_path_factory.mktemp("run") / "a"
    return out, run_sweep(load_spec(specs[0]), out, engine="serial", progress=False)


def _copy_run(run_a, tmp_path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(run_a[0], out)
    return out


def test_sweep_refuses_another_run_without_force(specs, run_a, tmp_path, capsys):
    a, b = specs
    out = _copy_run(run_a, tmp_path)
    first = run_a[1]
    assert main(["sweep", str(b), "--out", str(out), "--engine", "serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds a different run" in err and "--force" in err
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), first)

    with pytest.raises(OutputExists):
        run_sweep(load_spec(a), out, engine="serial", progress=False, quick=True)  # quick is another run too
    forced = run_sweep(load_spec(b), out, engine="serial", progress=False, force=True)
    assert not forced.equals(first)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), forced)


def test_sweep_refuses_a_non_empty_foreign_directory(specs, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    assert main(["sweep", str(specs[0]), "--out", str(out), "--engine", "serial", "--quiet"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "thesis.tex").read_text() == "precious"


# -- concurrent writers -----------------------------------------------------------------------------

def test_second_writer_fails_cleanly_while_the_first_holds_the_lock(specs, run_a, tmp_path):
    a, _ = specs
    out = _copy_run(run_a, tmp_path)
    reference = run_a[1]
    with locked(out):  # as a running sweep does
        r = subprocess.run([MCQUAD, "sweep", str(a), "--out", str(out), "--engine", "serial", "--quiet"],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "being written by another mcquad process" in r.stderr
    assert "Traceback" not in r.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), reference)


def test_two_real_sweeps_into_one_output(specs, run_a, tmp_path):
    a, _ = specs
    out = tmp_path / "out"
    cmd = [MCQUAD, "sweep", str(a), "--out", str(out), "--engine", "serial", "--quiet"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=180) for p in procs]
    codes = [p.returncode for p in procs]
    assert 0 in codes and set(codes) <= {0, 2}, results
    for code, (_, err) in zip(codes, results):
        if code == 2:  # the loser says so in one line
            assert "being written by another mcquad process" in err and "Traceback" not in err
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), run_a[1], check_exact=True)


def test_two_processes_collecting_into_one_output_take_turns(tmp_path):
    out = tmp_path / "set"
    cmd = [MCQUAD, "collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "300",
           "--refine", "4", "--engine", "serial", "--quiet", "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=180) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    got = TrajectorySet.load(out)
    ref = collect("mcquad/CartPole-v0", "cartpole/drop", 300, env_kwargs={"refine": 4}, engine="serial",
                  progress=False)
    assert got.rewards.tobytes() == ref.rewards.tobytes()
    assert not (tmp_path / "set.partial").exists()
