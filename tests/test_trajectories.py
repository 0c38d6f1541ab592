"""TrajectorySet: round trip, atomic save, integrity checks on load."""

import json

import numpy as np
import pytest

from mcquad import DataError, InvalidArgument, OutputExists, TrajectorySet


def make_set(dtype=np.float64):
    rng = np.random.default_rng(0)
    trajs = [rng.normal(size=n) for n in (1, 5, 17, 3)]
    ts = TrajectorySet.from_list(trajs, seeds=[10, 11, 12, 13], dt=0.5, meta={"env_id": "x"}, dtype=dtype)
    return ts, trajs


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_round_trip(tmp_path, dtype):
    ts, trajs = make_set(dtype)
    ts.save(tmp_path / "set")
    back = TrajectorySet.load(tmp_path / "set")
    assert len(back) == 4 and back.dt == 0.5 and back.meta["env_id"] == "x"
    np.testing.assert_array_equal(back.seeds, [10, 11, 12, 13])
    for a, b in zip(trajs, back):
        np.testing.assert_array_equal(np.asarray(a, dtype), b)
    assert back.rewards.dtype == dtype
    np.testing.assert_array_equal(back.lengths, [1, 5, 17, 3])
    assert back[-1].shape == (3,)
    with pytest.raises(IndexError):
        back[4]


def test_no_overwrite_without_force(tmp_path):
    ts, _ = make_set()
    ts.save(tmp_path / "set")
    with pytest.raises(OutputExists, match="already exists"):
        ts.save(tmp_path / "set")
    ts.save(tmp_path / "set", overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["set"]  # no temporary left behind


def test_corruption_is_detected(tmp_path):
    ts, _ = make_set()
    ts.save(tmp_path / "set")
    f = tmp_path / "set" / "rewards.npy"
    data = bytearray(f.read_bytes())
    data[-1] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(DataError, match="checksum"):
        TrajectorySet.load(tmp_path / "set")


def test_truncation_and_missing(tmp_path):
    ts, _ = make_set()
    ts.save(tmp_path / "set")
    f = tmp_path / "set" / "offsets.npy"
    f.write_bytes(f.read_bytes()[:-8])
    with pytest.raises(DataError):
        TrajectorySet.load(tmp_path / "set")
    with pytest.raises(DataError):
        TrajectorySet.load(tmp_path / "set", verify=False)
    with pytest.raises(DataError, match="no trajectory set"):
        TrajectorySet.load(tmp_path / "nothing")


def test_wrong_version(tmp_path):
    ts, _ = make_set()
    ts.save(tmp_path / "set")
    meta = json.loads((tmp_path / "set" / "meta.json").read_text())
    meta["format_version"] = 99
    (tmp_path / "set" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="format version 99"):
        TrajectorySet.load(tmp_path / "set")


@pytest.mark.parametrize("kwargs, match", [
    (dict(rewards=np.ones(3), offsets=[0, 2], seeds=[0]), "offsets"),
    (dict(rewards=np.ones(3), offsets=[0, 0, 3], seeds=[0, 1]), "at least one"),
    (dict(rewards=np.ones(3), offsets=[0, 3], seeds=[0, 1]), "seeds"),
    (dict(rewards=np.ones(3), offsets=[0, 3], seeds=[0], dt=0.0), "dt"),
    (dict(rewards=np.ones(3, int), offsets=[0, 3], seeds=[0]), "float"),
])
def test_bad_construction(kwargs, match):
    with pytest.raises(InvalidArgument, match=match):
        TrajectorySet(**kwargs)


def test_streamed_write_equals_save_byte_for_byte(tmp_path):
    from mcquad.trajectories import write_set

    rng = np.random.default_rng(3)
    parts = [rng.normal(size=n) for n in (5, 0, 17, 8)]
    ts = TrajectorySet.from_list(parts[:1] + parts[2:], dt=0.5, meta={"env_id": "x"}, dtype=np.float32)
    ts.save(tmp_path / "saved")
    write_set(tmp_path / "streamed", parts, ts.offsets, ts.seeds, dt=0.5, meta={"env_id": "x"},
              dtype=np.float32)
    for name in ("rewards", "offsets", "seeds"):
        saved = (tmp_path / "saved" / f"{name}.npy").read_bytes()
        assert saved == (tmp_path / "streamed" / f"{name}.npy").read_bytes()
    back = TrajectorySet.load(tmp_path / "streamed")
    assert back.rewards.dtype == np.float32 and np.array_equal(back.rewards, ts.rewards)
    with pytest.raises(InvalidArgument, match="pieces hold 5 rewards; offsets say 30"):
        write_set(tmp_path / "short", parts[:1], ts.offsets, ts.seeds, dt=0.5, meta={}, dtype=np.float32)
    assert not (tmp_path / "short").exists() and not list(tmp_path.glob(".short*"))


def test_a_loaded_set_vouches_for_its_rewards_once(tmp_path):
    from mcquad import quadrature as q

    ts = TrajectorySet.from_list([np.arange(5.0), np.ones(3)])
    assert not ts.rewards_known_finite  # in memory: may change, readers scan it
    ts.save(tmp_path / "s")
    loaded = TrajectorySet.load(tmp_path / "s")
    assert loaded.rewards_known_finite and loaded.rewards_known_finite
    assert not TrajectorySet.load(tmp_path / "s", mmap=False).rewards_known_finite
    loaded.rewards = np.array([1.0, np.nan, 0, 0, 0, 0, 0, 0])  # replaced: no longer vouched for
    assert not loaded.rewards_known_finite
    with pytest.raises(Exception, match="finite"):
        q.full_many(loaded)
