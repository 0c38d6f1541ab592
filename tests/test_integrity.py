"""Data integrity: damaged sets are a DataError, other runs are never overwritten without force,
and two processes writing one output cannot corrupt it."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcquad.cli import main
from mcquad.collect import collect
from mcquad.errors import DataError, InvalidArgument, OutputExists
from mcquad.experiments.runner import locked, run_sweep
from mcquad.experiments.spec import load_spec
from mcquad.outputs import inside, mark
from mcquad.testing.specs import cartpole_sweep
from mcquad.trajectories import FORMAT_VERSION, TrajectorySet, seal_meta

MCQUAD = str(Path(sys.executable).parent / "mcquad")


def tiny(refine: int) -> str:
    return cartpole_sweep("tiny", seed=3, trials=4, n_starts=5, budget_base=200, refine=refine,
                          budget_multipliers=[1, 4], methods=[{"name": "uniform", "values": [1, 4, 16]}])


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
    (path / "meta.json").write_text(json.dumps(seal_meta(meta)))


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


def test_corrupt_partial_chunk_is_discarded_and_recollected(tmp_path, capsys):
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    partial.mkdir()
    from mcquad.collect import collection_spec

    spec = collection_spec(SMALL["env_id"], SMALL["policy"], SMALL["n_starts"], env_kwargs=SMALL["env_kwargs"])
    (partial / "spec.json").write_text(json.dumps(spec))
    mark(partial, "partial")
    (partial / "chunk-00000-2.npz").write_bytes(b"PK\x03\x04 not really a zip")
    ts = collect(**SMALL, out=out)
    assert "discarded the damaged chunk 'chunk-00000-2.npz'" in capsys.readouterr().err
    assert ts.rewards.tobytes() == collect(**SMALL).rewards.tobytes() and not partial.exists()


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
    a.write_text(tiny(2))
    b.write_text(tiny(3))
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


# -- mcquad replaces or deletes only what it wrote itself --------------------------------------------

COLLECT_ARGV = ["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2",
                "--refine", "2", "--engine", "serial", "--quiet", "--out"]


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its content (None for directories)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize("force", [False, True])
def test_collect_never_touches_a_directory_of_user_files(tmp_path, capsys, force):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    before = _tree(tmp_path)
    assert main(COLLECT_ARGV + [str(mine)] + ["--force"] * force) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "files mcquad did not write" in err and "different run" not in err
    assert _tree(tmp_path) == before  # not a byte changed, no lock, no .partial, no .old-* left


@pytest.mark.parametrize("force", [False, True])
def test_collect_refuses_a_regular_file(tmp_path, capsys, force):
    f = tmp_path / "results.txt"
    f.write_text("precious")
    before = _tree(tmp_path)
    assert main(COLLECT_ARGV + [str(f)] + ["--force"] * force) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("out", ["{file}/below", "/proc/mcquad-test/out", "/proc/self/mcquad"])
def test_outputs_the_system_refuses_are_one_line(tmp_path, capsys, out, specs):
    (tmp_path / "file").write_text("x")
    out = out.format(file=tmp_path / "file")
    sweep = ["sweep", str(specs[0]), "--quiet", "--engine", "serial", "--out", out]
    for argv in (COLLECT_ARGV + [out], sweep):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and repr(out)[1:-1] in err or "/proc" in err, err
    assert (tmp_path / "file").read_text() == "x"


def test_force_replaces_a_set_mcquad_wrote_and_leaves_nothing_behind(tmp_path):
    out = tmp_path / "set"
    collect(**SMALL, out=out)
    assert collect(**{**SMALL, "n_starts": 3}, out=out, force=True).seeds.tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]  # no .partial, lock or .set.old-*


def test_failed_collect_leaves_nothing_behind(tmp_path, monkeypatch):
    from mcquad.envs.classic import CartPoleEnv

    def broken(cls, *a, **k):
        raise RuntimeError("the simulator failed")

    monkeypatch.setattr(CartPoleEnv, "rollout_batch", classmethod(broken))
    out = tmp_path / "new" / "set"
    with pytest.raises(RuntimeError, match="simulator failed"):
        collect(**SMALL, out=out)
    assert list(tmp_path.iterdir()) == []  # no set.partial/spec.json, no lock, not even the parent it made
    monkeypatch.undo()
    assert len(collect(**SMALL, out=out)) == 4  # and the rerun is not blocked


def test_corrupt_cached_set_in_a_sweep_is_replaced_with_force(specs, run_a, tmp_path, capsys):
    out = _copy_run(run_a, tmp_path)
    (data,) = [p for p in (out / "data").iterdir() if p.is_dir()]
    b = bytearray((data / "rewards.npy").read_bytes())
    b[-1] ^= 0x10
    (data / "rewards.npy").write_bytes(bytes(b))
    argv = ["sweep", str(specs[0]), "--out", str(out), "--engine", "serial", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "damaged" in err and "--force" in err and "different run" not in err
    assert main(argv + ["--force"]) == 0
    assert TrajectorySet.load(data).rewards.tobytes() == collect(**SMALL | {"n_starts": 5}).rewards.tobytes()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), run_a[1], check_exact=True)


def test_sweep_force_never_takes_a_foreign_directory(specs, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    before = _tree(tmp_path)
    assert main(["sweep", str(specs[0]), "--out", str(out), "--engine", "serial", "--quiet", "--force"]) == 2
    assert "holds no mcquad run" in capsys.readouterr().err
    assert _tree(tmp_path) == before


def test_sweep_force_over_a_different_run_removes_its_figures(specs, run_a, tmp_path):
    from mcquad.experiments.render import render

    out = _copy_run(run_a, tmp_path)
    (out / "notes.md").write_text("mine")  # a user's file beside the run is kept
    old = render(out, n_boot=20)
    spec_b = specs[1].read_text().replace('name = "tiny"', 'name = "other"')
    (tmp_path / "b.toml").write_text(spec_b)
    run_sweep(load_spec(tmp_path / "b.toml"), out, engine="serial", progress=False, force=True)
    for f in old["figure"] + [old["report"], old["summary"]]:
        assert not Path(f).exists(), f
    assert (out / "notes.md").read_text() == "mine"
    assert sorted(p.name for p in out.parent.iterdir()) == ["b.toml", "out"]  # the lock is gone too


def test_a_sweep_that_finished_no_job_does_not_block_the_corrected_rerun(specs, tmp_path, monkeypatch):
    import mcquad.experiments.runner as runner

    out = tmp_path / "out"
    monkeypatch.setattr(runner, "run_jobs", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("stop")))
    with pytest.raises(RuntimeError):
        run_sweep(load_spec(specs[0]), out, engine="serial", progress=False)
    monkeypatch.undo()
    run_sweep(load_spec(specs[1]), out, engine="serial", progress=False)  # another spec, no force needed
    assert json.loads((out / "run.json").read_text())["spec"] == load_spec(specs[1]).raw


@pytest.mark.parametrize("damage", ["truncate", "foreign"])
def test_a_damaged_or_foreign_part_is_recomputed_on_resume(specs, run_a, tmp_path, damage):
    out = _copy_run(run_a, tmp_path)
    (out / "results.parquet").unlink()
    part = next((out / "parts").rglob("*.parquet"))
    if damage == "truncate":
        part.write_bytes(part.read_bytes()[:100])
    else:
        pd.DataFrame({"x": [1, 2]}).to_parquet(part)
    got = run_sweep(load_spec(specs[0]), out, engine="serial", progress=False)
    pd.testing.assert_frame_equal(got, run_a[1], check_exact=True)


@pytest.mark.parametrize("field, value", [("label", "../evil"), ("label", "a/../../evil"), ("label", ".."),
                                          ("label", "x" * 300)])
def test_labels_cannot_lead_outside_the_output(tmp_path, field, value):
    spec = tmp_path / "evil.toml"
    spec.write_text(tiny(2).replace('label = "CartPole"', f'{field} = "{value}"'))
    out = tmp_path / "a" / "out"
    with pytest.raises(InvalidArgument):
        run_sweep(load_spec(spec), out, engine="serial", progress=False)
    outside = {str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if not p.is_relative_to(out)}
    assert outside <= {"a", "evil.toml"}  # the spec is refused when loaded, before anything is made


@pytest.mark.parametrize("parts", [("..",), ("a/../..",), ("/etc",), ("",), (".",), ("a\0b",), ("x" * 256,)])
def test_inside_refuses_parts_that_leave_the_directory(tmp_path, parts):
    with pytest.raises(InvalidArgument):
        inside(tmp_path, "data", *parts)


def test_inside_keeps_ordinary_names(tmp_path):
    assert inside(tmp_path, "parts", "CartPole", "adaptive-coarse", "0.5.parquet") == \
        tmp_path / "parts" / "CartPole" / "adaptive-coarse" / "0.5.parquet"


def test_lock_is_removed_and_a_waiter_never_shares_it(tmp_path):
    import threading

    from mcquad.outputs import lock, lock_path

    out = tmp_path / "out"
    inside_now, overlaps = [], []

    def hold():
        with lock(out, wait=True):
            inside_now.append(1)
            overlaps.append(len(inside_now))
            time.sleep(0.01)
            inside_now.pop()

    threads = [threading.Thread(target=hold) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert max(overlaps) == 1 and not lock_path(out).exists()


# -- provenance ----------------------------------------------------------------------------------------

def test_git_revision_only_from_mcquads_own_checkout(tmp_path):
    from mcquad import provenance

    rev = provenance.git_revision()
    assert rev is None or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", rev)
    # a copy of the package inside some other repository has no revision of its own
    repo = tmp_path / "project"
    (repo / "venv" / "mcquad").mkdir(parents=True)
    (repo / "pyproject.toml").write_text('[project]\nname = "mcquad"\n')  # even one claiming the name
    (repo / "venv" / "mcquad" / "__init__.py").write_text("")
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "-c", "user.email=a@b", "-c", "user.name=a", "commit", "-q",
                    "--allow-empty", "-m", "x"], check=True)
    assert provenance.git_revision(repo / "venv" / "mcquad") is None
    (repo / "src").mkdir()
    (repo / "venv" / "mcquad").rename(repo / "src" / "mcquad")  # now it is that checkout's package
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", provenance.git_revision(repo / "src" / "mcquad"))


def test_collected_data_record_the_git_revision(tmp_path):
    from mcquad.provenance import git_revision

    ts = collect(**SMALL, out=tmp_path / "set")
    assert "git_revision" in ts.meta and ts.meta["git_revision"] == git_revision()


# -- ownership by marker only ---------------------------------------------------------------------

def _user_sweep_lookalike(d: Path) -> None:
    """A directory of a user's that holds the names a sweep writes, without mcquad's marker."""
    (d / "parts").mkdir(parents=True)
    (d / "parts" / "mine.txt").write_text("precious")
    (d / "run.json").write_text("{}")


@pytest.mark.parametrize("force", [False, True])
def test_a_directory_is_mcquads_by_its_marker_not_by_its_file_names(specs, tmp_path, capsys, force):
    out = tmp_path / "mine"
    _user_sweep_lookalike(out)
    before = _tree(tmp_path)
    assert main(["sweep", str(specs[0]), "--out", str(out), "--engine", "serial", "--quiet"] + ["--force"] * force) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds no mcquad run" in err
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("force", [False, True])
def test_collect_never_removes_an_unmarked_partial_sibling(tmp_path, capsys, force):
    partial = tmp_path / "set.partial"
    partial.mkdir()
    (partial / "spec.json").write_text('{"a": 1}')
    (partial / "keep.txt").write_text("precious")
    before = _tree(tmp_path)
    assert main(COLLECT_ARGV + [str(tmp_path / "set")] + ["--force"] * force) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "set.partial" in err and "no .mcquad marker" in err
    assert _tree(tmp_path) == before


def test_a_users_file_inside_mcquads_partial_survives_the_collection(tmp_path):
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    partial.mkdir()
    mark(partial, "partial")
    (partial / "notes.txt").write_text("precious")
    assert len(collect(**SMALL, out=out)) == 4
    assert sorted(p.name for p in partial.iterdir()) == [".mcquad", "notes.txt"]  # chunks gone, the note kept


@pytest.mark.parametrize("force", [False, True])
def test_force_never_removes_a_users_file_inside_an_mcquad_set(tmp_path, capsys, force):
    out = tmp_path / "set"
    collect(**SMALL, out=out)
    (out / "notes.txt").write_text("precious")
    before = _tree(tmp_path)
    assert main(COLLECT_ARGV + [str(out)] + ["--force"] * force) == 2  # another spec: a replacement
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ("notes.txt" in err if force else "--force" in err)
    assert _tree(tmp_path) == before


def test_plot_writes_only_into_a_marked_sweep_and_never_over_a_users_file(run_a, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    for name in ("results.parquet", "manifest.json"):
        shutil.copy(run_a[0] / name, mine)
    (mine / "report.md").write_text("precious")
    before = _tree(tmp_path)
    assert main(["plot", str(mine), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a sweep output of mcquad's" in err
    assert _tree(tmp_path) == before

    out = _copy_run(run_a, tmp_path)
    (out / "summary.csv").write_text("precious")  # in mcquad's sweep, but not recorded as mcquad's
    assert main(["plot", str(out), "--quiet"]) == 2
    assert "summary.csv" in capsys.readouterr().err and (out / "summary.csv").read_text() == "precious"
    (out / "summary.csv").unlink()
    assert main(["plot", str(out), "--quiet"]) == 0 and main(["plot", str(out), "--quiet"]) == 0  # its own: rewritten


@pytest.mark.parametrize("edit, says", [
    ({"name": "../evil"}, "'name': '../evil' cannot be a file name"),
    ({"name": "/tmp/evil"}, "'name': '/tmp/evil' cannot be a file name"),
    ({"name": None}, "'name' is missing or not a str"),
    ({"envs": None}, "'envs' is missing or not a dict"),
    ({"envs": {"CartPole": {}}}, "lacks 'n_starts'"),
    ({"report": "../x"}, "is not one mcquad writes"),
    ({"seconds": {}}, "'seconds' needs numbers"),
])
def test_plot_of_a_hand_edited_manifest_is_one_line_and_writes_nothing_outside(run_a, tmp_path, capsys, edit, says):
    """A manifest's name becomes a figure's file name: a hand-edited one cannot lead outside the output, and a
    missing or mistyped key is one line, never a traceback."""
    out = _copy_run(run_a, tmp_path)
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, **edit}))
    before = _tree(tmp_path)
    assert main(["plot", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert _tree(tmp_path) == before and not list(Path("/tmp").glob("evil.*"))


@pytest.mark.parametrize("content", [b"my notes", b"mcquad lock\nand more"])
def test_a_lock_file_mcquad_did_not_write_is_left_alone(tmp_path, capsys, content):
    lock_file = tmp_path / ".set.mcquad-lock"
    lock_file.write_bytes(content)
    assert main(COLLECT_ARGV + [str(tmp_path / "set")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lock file" in err and "did not write" in err
    assert lock_file.read_bytes() == content and not (tmp_path / "set").exists()


@pytest.mark.parametrize("out", [".", "/"])
def test_dot_and_root_as_output_are_one_line(tmp_path, capsys, monkeypatch, specs, out):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "thesis.tex").write_text("precious")
    before = _tree(tmp_path)
    for argv in (COLLECT_ARGV + [out], ["sweep", str(specs[0]), "--quiet", "--engine", "serial", "--out", out]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
    assert _tree(tmp_path) == before


def test_collect_into_an_empty_current_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(COLLECT_ARGV + ["."]) == 0
    assert len(TrajectorySet.load(tmp_path)) == 2
    assert sorted(p.name for p in tmp_path.parent.iterdir() if p.name.startswith(tmp_path.name)) == [tmp_path.name]


# -- metadata that cannot lie ---------------------------------------------------------------------

def test_hand_edited_meta_fails_its_checksum(saved, capsys):
    meta = _meta(saved)
    meta["dt"] = 1000.0  # would scale every value by 1000
    (saved / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="checksum mismatch for .*meta.json"):
        TrajectorySet.load(saved)
    with pytest.raises(DataError, match="meta.json"):
        TrajectorySet.load(saved, verify=False)  # the metadata's own checksum is always checked
    assert main(["estimate", str(saved), "--method", "uniform", "--param", "1", "--budget", "50",
                 "--trials", "2"]) == 2
    assert "meta.json" in capsys.readouterr().err


@pytest.mark.parametrize("key, value, match", [
    ("format_version", True, "format version"), ("format_version", 2.0, "format version"),
    ("n_trajectories", -4, "n_trajectories"), ("n_trajectories", 5, "says 5 trajectories"),
    ("n_trajectories", True, "n_trajectories"), ("dt", True, "dt must be"), ("dt", "1", "dt must be"),
    ("dt", 0, "dt must be"), ("dtype", "float32", "dtype"), ("sha256", None, "sha256"),
])
def test_meta_schema_holds_under_a_valid_checksum(saved, key, value, match):
    meta = _meta(saved)
    meta[key] = value
    (saved / "meta.json").write_text(json.dumps(seal_meta(meta)))
    with pytest.raises(DataError, match=match):
        TrajectorySet.load(saved)


def test_a_version_1_set_is_read_with_its_schema_checked(saved):
    meta = {k: v for k, v in _meta(saved).items() if k != "meta_sha256"}
    (saved / "meta.json").write_text(json.dumps({**meta, "format_version": 1}))
    assert TrajectorySet.load(saved).dt == 0.5
    (saved / "meta.json").write_text(json.dumps({**meta, "format_version": 1, "dt": -1}))
    with pytest.raises(DataError, match="dt must be"):
        TrajectorySet.load(saved)


@pytest.mark.parametrize("stamp", [b"{bad", b"[1, 2]", b"\xff\xfe", None])
def test_a_damaged_partial_spec_is_one_line_and_force_recovers(tmp_path, capsys, stamp):
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    partial.mkdir()
    mark(partial, "partial")
    (partial / "chunk-00000-2.npz").write_bytes(b"whose?")
    if stamp is not None:
        (partial / "spec.json").write_bytes(stamp)
    assert main(COLLECT_ARGV + [str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "damaged spec.json" in err and "--force" in err
    assert main(COLLECT_ARGV + [str(out), "--force"]) == 0
    assert "discarded" in capsys.readouterr().err
    assert len(TrajectorySet.load(out)) == 2 and not partial.exists()


def test_the_partial_spec_is_written_atomically(tmp_path, monkeypatch):
    import mcquad.collect as C

    write_text = Path.write_text

    def crash_half_way(self, text, *a, **k):  # a crash while spec.json is being written
        if "spec.json" in self.name:
            write_text(self, text[: len(text) // 2], *a, **k)
            raise KeyboardInterrupt
        return write_text(self, text, *a, **k)

    out = tmp_path / "set"
    spec = C.collection_spec(SMALL["env_id"], SMALL["policy"], SMALL["n_starts"], env_kwargs=SMALL["env_kwargs"])
    C._partial_dir(out, spec)
    monkeypatch.setattr(Path, "write_text", crash_half_way)
    with pytest.raises(KeyboardInterrupt):
        C._partial_dir(out, spec)
    monkeypatch.undo()
    assert json.loads((tmp_path / "set.partial" / "spec.json").read_text()) == spec  # the old stamp, whole


@pytest.mark.parametrize("command", ["collect", "import-rewards", "sweep"])
def test_a_symlinked_output_is_refused_and_neither_it_nor_its_target_changes(run_a, specs, tmp_path, capsys,
                                                                             command):
    """An --out that is a link (to an mcquad set or sweep, here) is the user's: with --force it used to be
    replaced by a new directory (collect, import-rewards) or written through (sweep)."""
    target = _copy_run(run_a, tmp_path) if command == "sweep" else tmp_path / "set"
    if command != "sweep":
        collect(**SMALL, out=target)
    link = tmp_path / "link"
    link.symlink_to(target)
    (tmp_path / "r.csv").write_text("episode,step,reward\n0,0,1\n0,1,2\n")
    argv = {"collect": COLLECT_ARGV + [str(link)],
            "import-rewards": ["import-rewards", str(tmp_path / "r.csv"), "--quiet", "--out", str(link)],
            "sweep": ["sweep", str(specs[1]), "--engine", "serial", "--quiet", "--out", str(link)]}[command]
    before = _tree(target)
    assert main(argv + ["--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a symbolic link" in err, err
    assert link.is_symlink() and _tree(target) == before
