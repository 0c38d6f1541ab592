"""Nothing of the user's is changed: random trees of user files and mcquad outputs, random commands with
and without ``--force``; every file and folder the user made is still there, byte for byte."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mcquad.cli import main
from mcquad.outputs import mark
from mcquad.testing.specs import cartpole_sweep
from mcquad.trajectories import TrajectorySet


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("pristine")
    rng = np.random.default_rng(0)
    TrajectorySet.from_list([rng.normal(size=n) for n in (3, 5)], meta={"env_id": "x"}).save(d / "set")
    (d / "r.csv").write_text("episode,step,reward\n0,0,1\n0,1,2\n1,0,3\n")
    (d / "spec.toml").write_text(cartpole_sweep("own", trials=2, n_starts=3, budget_base=100, refine=2,
                                                budget_multipliers=[1],
                                                methods=[{"name": "uniform", "values": [2]}]))
    return {"set": d / "set", "csv": d / "r.csv", "spec": d / "spec.toml"}


USER_NAMES = ["notes.txt", "run.json", "meta.json", "spec.json", "report.md", "summary.csv", "results.parquet",
              "manifest.json", "rewards.npy", "parts/mine.txt", "data/mine.txt", "chunk-00000-2.npz"]

# what the output path holds before the command
OUT_STATES = ["absent", "empty", "user", "file", "mcquad-set", "mcquad-set+user", "marked-sweep+user",
              "fake-set"]
PARTIAL_STATES = ["absent", "user", "marked+user"]


def _user_files(d: Path, names) -> list[Path]:
    out = []
    for n in names:
        p = d / n
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"precious {n}")
        out.append(p)
    return out


def _build(root: Path, pristine: dict, out_state: str, partial_state: str, user_lock: bool, names) -> list[Path]:
    """The tree under ``root``; returns the user's paths (files and the folders holding them)."""
    out, mine = root / "out", []
    if out_state == "empty":
        out.mkdir()
    elif out_state == "user":
        mine += _user_files(out, names)
    elif out_state == "file":
        out.write_text("precious file")
        mine.append(out)
    elif out_state.startswith("mcquad-set"):
        shutil.copytree(pristine["set"], out)
        if out_state.endswith("+user"):
            mine += _user_files(out, [n for n in names if not (out / n).exists()])
    elif out_state == "marked-sweep+user":
        out.mkdir()
        mark(out, "sweep")
        mine += _user_files(out, names)
    elif out_state == "fake-set":  # looks like a set, but its checksums are not its arrays'
        shutil.copytree(pristine["set"], out)
        (out / ".mcquad").unlink()
        meta = json.loads((out / "meta.json").read_text())
        meta["sha256"]["rewards"] = "0" * 64
        (out / "meta.json").write_text(json.dumps(meta))
        mine += [p for p in out.iterdir()]
    partial = root / "out.partial"
    if partial_state == "user":
        mine += _user_files(partial, ["spec.json", "keep.txt"])
    elif partial_state == "marked+user":
        partial.mkdir()
        mark(partial, "partial")
        mine += _user_files(partial, ["keep.txt"])
    if user_lock:
        mine += _user_files(root, [".out.mcquad-lock"])
    return mine


def _argv(command: str, root: Path, pristine: dict) -> list[str]:
    out = str(root / "out")
    return {
        "collect": ["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2",
                    "--refine", "2", "--engine", "serial", "--out", out],
        "import-rewards": ["import-rewards", str(pristine["csv"]), "--out", out],
        "sweep": ["sweep", str(pristine["spec"]), "--engine", "serial", "--out", out],
        "plot": ["plot", out],
    }[command]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(out_state=st.sampled_from(OUT_STATES), partial_state=st.sampled_from(PARTIAL_STATES),
       user_lock=st.booleans(), names=st.lists(st.sampled_from(USER_NAMES), min_size=1, max_size=4, unique=True),
       command=st.sampled_from(["collect", "import-rewards", "sweep", "plot"]), force=st.booleans())
# a user's results.parquet and run.json inside a directory mcquad marked as a sweep
@example(out_state="marked-sweep+user", partial_state="absent", user_lock=False,
         names=["run.json", "results.parquet"], command="sweep", force=True)
@example(out_state="user", partial_state="user", user_lock=True, names=["run.json", "parts/mine.txt"],
         command="sweep", force=True)
def test_random_trees_and_commands_never_change_what_is_the_users(pristine, out_state, partial_state, user_lock,
                                                                  names, command, force):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        mine = _build(root, pristine, out_state, partial_state, user_lock, names)
        before = {p: (p.read_bytes() if p.is_file() else None) for p in mine}
        argv = _argv(command, root, pristine) + ["--quiet"] + (["--force"] if force and command != "plot" else [])
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(argv)
        assert rc in (0, 2) and "Traceback" not in err.getvalue()
        assert rc == 0 or err.getvalue().count("\n") == 1, err.getvalue()
        for p, content in before.items():
            assert p.exists(), f"{p.relative_to(root)} of the user's was removed by {argv}"
            if content is not None:
                assert p.read_bytes() == content, f"{p.relative_to(root)} of the user's was changed by {argv}"
