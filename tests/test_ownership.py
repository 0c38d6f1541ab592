"""Nothing of the user's is changed: random trees of user files and mcquad outputs, random commands with
and without ``--force``; every file and folder the user made is still there, byte for byte."""

from __future__ import annotations

import contextlib
import io
import json
import os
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
    return {"set": d / "set", "csv": d / "r.csv", "spec": d / "spec.toml", "minari": _minari_datasets(d)}


def _minari_datasets(d: Path) -> Path | None:
    """A Minari datasets directory holding a dataset mcquad exported (mcquad/x/ours-v0) and one of
    someone else's (user/x/theirs-v0); None without Minari."""
    try:
        import gymnasium as gym
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        return None
    from mcquad.minari_io import export_minari

    root = d / "minari"
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        export_minari(d / "set", "mcquad/x/ours-v0")
        buf = EpisodeBuffer(id=0, observations=np.zeros((3, 1)), actions=np.zeros((2, 1)), rewards=np.ones(2),
                            terminations=np.array([False, True]), truncations=np.zeros(2, dtype=bool), infos={})
        minari.create_dataset_from_buffers("user/x/theirs-v0", [buf], observation_space=gym.spaces.Box(-1, 1, (1,)),
                                           action_space=gym.spaces.Box(-1, 1, (1,)), author="someone")
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    return root


USER_NAMES = ["notes.txt", "run.json", "meta.json", "spec.json", "report.md", "summary.csv", "results.parquet",
              "manifest.json", "rewards.npy", "parts/mine.txt", "data/mine.txt", "chunk-00000-2.npz"]

# what the output path holds before the command
OUT_STATES = ["absent", "empty", "user", "file", "mcquad-set", "mcquad-set+user", "marked-sweep+user",
              "fake-set"]
PARTIAL_STATES = ["absent", "user", "marked+user"]
# the Minari datasets directory: mcquad's export of the id the commands name, someone else's dataset of
# that id, or mcquad's export holding a file of the user's
MINARI_STATES = ["absent", "ours", "theirs", "ours+user"]
MINARI_ID = "ns/x/data-v0"


def _user_files(d: Path, names) -> list[Path]:
    out = []
    for n in names:
        p = d / n
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"precious {n}")
        out.append(p)
    return out


def _build(root: Path, pristine: dict, out_state: str, partial_state: str, user_lock: bool, names,
           minari_state: str = "absent") -> list[Path]:
    """The tree under ``root``; returns the user's paths (files and the folders holding them)."""
    out, mine = root / "out", []
    if minari_state != "absent" and pristine["minari"] is not None:
        src = pristine["minari"] / ("user/x/theirs-v0" if minari_state == "theirs" else "mcquad/x/ours-v0")
        dst = root / "minari" / MINARI_ID
        shutil.copytree(src, dst)
        meta = dst / "data" / "metadata.json"
        if meta.exists():  # the dataset's own id, as Minari records it
            meta.write_text(meta.read_text().replace(src.relative_to(pristine["minari"]).as_posix(), MINARI_ID))
        if minari_state == "theirs":
            mine += [p for p in dst.rglob("*")]
        elif minari_state == "ours+user":
            mine += _user_files(dst, ["notes.txt"])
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
        "export-minari": ["export-minari", str(pristine["set"]), "--dataset-id", MINARI_ID],
        "import-minari": ["import-minari", MINARI_ID, "--out", out],
    }[command]


COMMANDS = ["collect", "import-rewards", "sweep", "plot", "export-minari", "import-minari"]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(out_state=st.sampled_from(OUT_STATES), partial_state=st.sampled_from(PARTIAL_STATES),
       user_lock=st.booleans(), names=st.lists(st.sampled_from(USER_NAMES), min_size=1, max_size=4, unique=True),
       command=st.sampled_from(COMMANDS), force=st.booleans(), minari_state=st.sampled_from(MINARI_STATES))
# a user's results.parquet and run.json inside a directory mcquad marked as a sweep
@example(out_state="marked-sweep+user", partial_state="absent", user_lock=False,
         names=["run.json", "results.parquet"], command="sweep", force=True, minari_state="absent")
@example(out_state="user", partial_state="user", user_lock=True, names=["run.json", "parts/mine.txt"],
         command="sweep", force=True, minari_state="absent")
@example(out_state="absent", partial_state="absent", user_lock=False, names=["notes.txt"],
         command="export-minari", force=True, minari_state="theirs")
@example(out_state="absent", partial_state="absent", user_lock=False, names=["notes.txt"],
         command="export-minari", force=True, minari_state="ours+user")
@example(out_state="mcquad-set+user", partial_state="absent", user_lock=False, names=["notes.txt"],
         command="import-minari", force=True, minari_state="ours")
def test_random_trees_and_commands_never_change_what_is_the_users(pristine, out_state, partial_state, user_lock,
                                                                  names, command, force, minari_state):
    if "minari" in command and pristine["minari"] is None:
        pytest.skip("Minari is not installed")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        mine = _build(root, pristine, out_state, partial_state, user_lock, names, minari_state)
        before = {p: (p.read_bytes() if p.is_file() else None) for p in mine}
        argv = _argv(command, root, pristine) + ["--quiet"] + (["--force"] if force and command != "plot" else [])
        err = io.StringIO()
        old = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(root / "minari")
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                rc = main(argv)
        finally:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH")
            else:
                os.environ["MINARI_DATASETS_PATH"] = old
        assert rc in (0, 2) and "Traceback" not in err.getvalue()
        assert rc == 0 or err.getvalue().count("\n") == 1, err.getvalue()
        for p, content in before.items():
            assert p.exists(), f"{p.relative_to(root)} of the user's was removed by {argv}"
            if content is not None:
                assert p.read_bytes() == content, f"{p.relative_to(root)} of the user's was changed by {argv}"
