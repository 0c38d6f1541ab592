"""Reward files -> TrajectorySet: every format gives the same set; bad files get one clear error."""

import numpy as np
import pandas as pd
import pytest

from mcquad import TrajectorySet
from mcquad.cli import main
from mcquad.errors import DataError, InvalidArgument
from mcquad.reward_files import read_rewards

TRAJ = [np.array([1.0, 2.0, 3.0]), np.array([0.5]), np.array([-1.0, 4.0])]


def long_form(key="step", scale=1.0):
    rows = [(f"ep{e}", k * scale, r) for e, t in enumerate(TRAJ) for k, r in enumerate(t)]
    return pd.DataFrame(rows, columns=["episode", key, "reward"]).sample(
        frac=1.0, random_state=0
    )  # any order


def check(ts, dt=1.0):
    assert isinstance(ts, TrajectorySet) and len(ts) == 3 and ts.dt == dt
    for a, b in zip(ts, TRAJ):
        np.testing.assert_array_equal(a, b)


def test_every_format(tmp_path):
    padded = np.full((3, 3), np.nan)
    for s, t in enumerate(TRAJ):
        padded[s, : len(t)] = t
    np.save(tmp_path / "a.npy", padded)
    check(read_rewards(tmp_path / "a.npy"))
    flat = np.concatenate(TRAJ)
    np.savez(tmp_path / "b.npz", rewards=flat, lengths=np.array([3, 1, 2]))
    check(read_rewards(tmp_path / "b.npz", dt=0.5), dt=0.5)
    np.savez(tmp_path / "c.npz", rewards=flat, offsets=np.array([0, 3, 4, 6]))
    check(read_rewards(tmp_path / "c.npz"))
    long_form().to_csv(tmp_path / "d.csv", index=False)
    check(read_rewards(tmp_path / "d.csv"))
    long_form("time", 0.25).to_parquet(tmp_path / "e.parquet")
    check(read_rewards(tmp_path / "e.parquet"), dt=0.25)  # dt from the time column


BAD = [
    ("r.npy", lambda p: np.save(p, np.array([[1.0, np.nan, 2.0]])), "ragged"),
    ("r.npy", lambda p: np.save(p, np.array([[1.0, np.inf]])), "finite"),
    ("r.npy", lambda p: np.save(p, np.ones(3)), "2-D"),
    ("r.npy", lambda p: np.save(p, np.array([[np.nan, np.nan]])), "empty"),
    ("r.npz", lambda p: np.savez(p, rewards=np.ones(3)), "lengths"),
    ("r.npz", lambda p: np.savez(p, rewards=np.ones(3), lengths=np.array([2, 2])), "split"),
    ("r.npz", lambda p: np.savez(p, rewards=np.array([1.0, np.nan]), offsets=np.array([0, 2])), "finite"),
    (
        "r.csv",
        lambda p: pd.DataFrame({"episode": [0, 0], "step": [0, 2], "reward": [1, 2]}).to_csv(p),
        "missing",
    ),
    (
        "r.csv",
        lambda p: pd.DataFrame({"episode": [0, 0], "step": [0, 0], "reward": [1, 2]}).to_csv(p),
        "repeated",
    ),
    ("r.csv", lambda p: pd.DataFrame({"episode": [0], "reward": [1]}).to_csv(p), "columns"),
    (
        "r.csv",
        lambda p: pd.DataFrame({"episode": [0, 0, 0], "time": [0, 1, 3], "reward": [1, 2, 3]}).to_csv(p),
        "unequally",
    ),
    (
        "r.csv",
        lambda p: pd.DataFrame({"episode": [0, 0], "step": [0, 1], "reward": [1, np.nan]}).to_csv(p),
        "finite",
    ),
    ("r.txt", lambda p: p.write_text("1 2 3"), "unknown format"),
    # a row without an episode (or step) would be dropped by a groupby: refused instead
    ("r.csv", lambda p: p.write_text("episode,step,reward\n0,0,1\n0,1,2\n,0,5\n"), "row 3 has no episode"),
    ("r.csv", lambda p: p.write_text("episode,step,reward\n0,0,1\n0,,2\n"), "row 2 has no step"),
    ("e.npy", lambda p: np.save(p, np.zeros((0, 5))), "no trajectories"),
    ("e.npz", lambda p: np.savez(p, rewards=np.zeros(0), lengths=np.zeros(0, np.int64)), "non-empty"),
]


@pytest.mark.parametrize("name, write, match", BAD)
def test_bad_files_name_the_problem(tmp_path, name, write, match):
    write(tmp_path / name)
    with pytest.raises((DataError, InvalidArgument), match=match):
        read_rewards(tmp_path / name)


def test_cli_writes_a_set_and_bad_input_is_one_line(tmp_path, capsys):
    long_form().to_csv(tmp_path / "d.csv", index=False)
    assert (
        main(["import-rewards", str(tmp_path / "d.csv"), "--out", str(tmp_path / "set"), "--dt", "0.1"]) == 0
    )
    check(TrajectorySet.load(tmp_path / "set"), dt=0.1)
    capsys.readouterr()
    np.save(tmp_path / "bad.npy", np.array([[1.0, np.nan, 2.0]]))
    assert main(["import-rewards", str(tmp_path / "bad.npy"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ragged" in err


def test_an_empty_file_writes_nothing_and_is_one_line(tmp_path, capsys):
    np.save(tmp_path / "e.npy", np.zeros((0, 5)))
    assert main(["import-rewards", str(tmp_path / "e.npy"), "--out", str(tmp_path / "set")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no trajectories" in err
    assert not (tmp_path / "set").exists()


def test_a_file_declaring_more_than_memory_holds_is_refused_before_reading(tmp_path, capsys, monkeypatch):
    """A small compressed file can declare terabytes: its declared size is checked before any is read."""
    from mcquad import memory

    n = 2_000_000  # 16 MB of float64 zeros, a few kB compressed
    np.savez_compressed(tmp_path / "z.npz", rewards=np.zeros(n), lengths=np.array([n]))
    pd.DataFrame({"episode": np.zeros(n, np.int64), "step": np.arange(n), "reward": np.zeros(n)}).to_parquet(
        tmp_path / "z.parquet")
    assert (tmp_path / "z.npz").stat().st_size < 10**6
    monkeypatch.setattr(memory, "available_memory", lambda: 20 * 2**20)  # 20 MB to spare
    read = []
    monkeypatch.setattr(np, "load", lambda *a, **k: read.append(a) or pytest.fail("read before the check"))
    for name, says in (("z.npz", "16,000,"), ("z.parquet", "2,000,000 rows")):
        assert main(["import-rewards", str(tmp_path / name), "--out", str(tmp_path / "set")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and says in err and "of memory; 20 MB is available" in err, err
        assert not (tmp_path / "set").exists()
    monkeypatch.undo()
    assert main(["import-rewards", str(tmp_path / "z.npz"), "--out", str(tmp_path / "set"), "--quiet"]) == 0
