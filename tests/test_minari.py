"""Minari export/import: a round trip gives back the same rewards and metadata."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("h5py")

import minari  # noqa: E402

from mcquad import minari_io  # noqa: E402
from mcquad.cli import main  # noqa: E402
from mcquad.collect import collect  # noqa: E402
from mcquad.errors import DataError, InvalidArgument, OutputExists  # noqa: E402
from mcquad.trajectories import TrajectorySet  # noqa: E402

DATASET = "mcquad/CartPole/drop-v0"


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture(scope="module")
def cartpole(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "cartpole"
    collect("mcquad/CartPole-v0", "cartpole/drop", 5, seed0=7, env_kwargs={"refine": 3}, out=out,
            engine="serial", progress=False)
    return out


def test_round_trip_same_rewards_and_metadata(cartpole, tmp_path, minari_root, monkeypatch):
    monkeypatch.setattr(minari_io, "_BATCH", 2)  # several batches of episodes
    ts = TrajectorySet.load(cartpole)
    ds = minari_io.export_minari(cartpole, DATASET)
    assert (minari_root / "mcquad" / "CartPole" / "drop-v0" / "data" / "main_data.hdf5").is_file()
    assert ds.total_episodes == len(ts) and ds.total_steps == int(ts.lengths.sum())

    back = minari_io.import_minari(DATASET, tmp_path / "back")
    assert back.rewards.dtype == ts.rewards.dtype and back.rewards.tobytes() == ts.rewards.tobytes()
    assert np.array_equal(back.offsets, ts.offsets) and np.array_equal(back.seeds, ts.seeds)
    assert back.dt == ts.dt
    assert back.meta == ts.meta
    assert TrajectorySet.load(tmp_path / "back").meta == ts.meta


def test_dataset_is_valid_minari_with_time_grid_and_spec_in_metadata(cartpole):
    ts = TrajectorySet.load(cartpole)
    minari_io.export_minari(cartpole, DATASET)
    ds = minari.load_dataset(DATASET)  # what any Minari user does
    info = ds.storage.metadata["mcquad"]
    assert info["dt"] == ts.dt and info["time_grid"] == {"start": 0.0, "step": ts.dt, "unit": "fine steps"}
    assert info["env_id"] == "mcquad/CartPole-v0" and info["env_kwargs"] == {"refine": 3}
    assert info["policy"] == "cartpole/drop" and info["seeds"] == [7, 8, 9, 10, 11]
    assert info["fine_dt_seconds"] == pytest.approx(0.02 / 3)
    for s, ep in enumerate(ds.iterate_episodes()):
        L = ts.lengths[s]
        assert np.array_equal(ep.rewards, ts[s])
        assert ep.observations.shape == (L + 1, 1) and ep.actions.shape == (L,)
        assert np.array_equal(ep.observations[:, 0], np.arange(L + 1) * ts.dt)  # the sample times
        assert ep.terminations.sum() + ep.truncations.sum() == 1  # only the last step ends it
        assert ep.terminations[-1] or ep.truncations[-1]
    assert ds.observation_space.contains(ep.observations[0]) and ds.action_space.contains(int(ep.actions[0]))


def test_dt_in_seconds_survives(tmp_path):
    ts = TrajectorySet.from_list([np.linspace(0, 1, 4), np.ones(2, np.float32)], seeds=[3, 9], dt=0.25,
                                 meta={"env_id": "toy"}, dtype=np.float32)
    ts.save(tmp_path / "toy")
    minari_io.export_minari(tmp_path / "toy", "toy/line-v1")
    back = minari_io.import_minari("toy/line-v1")
    assert back.dt == 0.25 and back.rewards.dtype == np.float32
    assert back.rewards.tobytes() == ts.rewards.tobytes()
    assert minari.load_dataset("toy/line-v1").storage.metadata["mcquad"]["time_grid"]["unit"] == "seconds"


def test_existing_dataset_and_output_need_force(cartpole, tmp_path):
    minari_io.export_minari(cartpole, DATASET)
    with pytest.raises(OutputExists, match="already exists"):
        minari_io.export_minari(cartpole, DATASET)
    minari_io.export_minari(cartpole, DATASET, force=True)
    taken = TrajectorySet.load(cartpole).subset([0, 1]).save(tmp_path / "taken")
    with pytest.raises(OutputExists):
        minari_io.import_minari(DATASET, taken)
    assert len(TrajectorySet.load(taken)) == 2
    assert len(minari_io.import_minari(DATASET, taken, force=True)) == 5


def test_import_never_replaces_a_directory_mcquad_did_not_write(cartpole, tmp_path):
    minari_io.export_minari(cartpole, DATASET, force=True)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    with pytest.raises(OutputExists, match="mcquad replaces only its own"):
        minari_io.import_minari(DATASET, mine, force=True)
    with pytest.raises(InvalidArgument, match="is a file"):
        minari_io.import_minari(DATASET, mine / "notes.txt", force=True)
    assert (mine / "notes.txt").read_text() == "precious"
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("bad", ["nover", "a/b/c/d-v0", "", "x y-v0"])
def test_bad_dataset_ids(bad, cartpole):
    with pytest.raises(InvalidArgument, match="dataset_id"):
        minari_io.export_minari(cartpole, bad)


def test_missing_dataset_is_a_data_error():
    with pytest.raises(DataError, match="no local Minari dataset"):
        minari_io.import_minari("mcquad/CartPole/absent-v0")


@pytest.mark.filterwarnings("ignore::UserWarning")  # Minari's advice on metadata
def test_foreign_minari_dataset_imports_rewards(tmp_path):
    """A dataset not written by mcquad: episode rewards, dt = 1, its metadata under meta['minari']."""
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    bufs = [EpisodeBuffer(id=i, observations=np.zeros((n + 1, 2)), actions=np.zeros((n, 1)),
                          rewards=np.arange(n, dtype=np.float64), terminations=np.eye(n, dtype=bool)[-1],
                          truncations=np.zeros(n, dtype=bool), infos={}) for i, n in enumerate((3, 6))]
    minari.create_dataset_from_buffers("other/thing-v0", bufs, observation_space=gym.spaces.Box(-1, 1, (2,)),
                                       action_space=gym.spaces.Box(-1, 1, (1,)), author="someone")
    ts = minari_io.import_minari("other/thing-v0")
    assert ts.dt == 1.0 and list(ts.lengths) == [3, 6]
    assert np.array_equal(ts[1], np.arange(6.0))
    assert ts.meta["minari_dataset_id"] == "other/thing-v0"


def test_cli_round_trip(cartpole, tmp_path, capsys):
    assert main(["export-minari", str(cartpole), "--dataset-id", DATASET]) == 0
    assert "5 episodes" in capsys.readouterr().out
    assert main(["export-minari", str(cartpole), "--dataset-id", DATASET]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--force" in err
    assert main(["import-minari", DATASET, "--out", str(tmp_path / "back")]) == 0
    back = TrajectorySet.load(tmp_path / "back")
    ts = TrajectorySet.load(cartpole)
    assert back.rewards.tobytes() == ts.rewards.tobytes()
    assert json.dumps(back.meta, sort_keys=True) == json.dumps(ts.meta, sort_keys=True)


@pytest.mark.parametrize("bad", ["../x-v0", "../../x-v0", "ns/../x-v0", "ns/env/..-v0", ".hidden/x-v0", "/abs/x-v0"])
def test_dataset_ids_cannot_lead_outside_the_datasets_directory(bad, cartpole, tmp_path, minari_root, capsys):
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv in (["export-minari", str(cartpole), "--dataset-id", bad, "--force"],
                 ["import-minari", bad, "--out", str(tmp_path / "set")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "dataset_id" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written beside the datasets


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_export_force_never_deletes_a_dataset_mcquad_did_not_write(cartpole, minari_root, capsys):
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    buf = EpisodeBuffer(id=0, observations=np.zeros((3, 1)), actions=np.zeros((2, 1)), rewards=np.ones(2),
                        terminations=np.array([False, True]), truncations=np.zeros(2, dtype=bool), infos={})
    minari.create_dataset_from_buffers(DATASET, [buf], observation_space=gym.spaces.Box(-1, 1, (1,)),
                                       action_space=gym.spaces.Box(-1, 1, (1,)), author="someone")
    theirs = minari_root / DATASET
    before = {p: p.read_bytes() for p in theirs.rglob("*") if p.is_file()}
    assert main(["export-minari", str(cartpole), "--dataset-id", DATASET, "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not written by mcquad" in err
    assert {p: p.read_bytes() for p in theirs.rglob("*") if p.is_file()} == before

    minari_io.export_minari(cartpole, "mcquad/CartPole/mine-v0")  # mcquad's own: replaced with force
    (minari_root / "mcquad/CartPole/mine-v0" / "notes.txt").write_text("precious")
    with pytest.raises(OutputExists, match="not written by mcquad"):  # ... unless it holds a file of yours
        minari_io.export_minari(cartpole, "mcquad/CartPole/mine-v0", force=True)
    (minari_root / "mcquad/CartPole/mine-v0" / "notes.txt").unlink()
    assert minari_io.export_minari(cartpole, "mcquad/CartPole/mine-v0", force=True).total_episodes == 5


@pytest.mark.parametrize("edit", [{"dt": 1000.0}, {"seeds": [0, 1, 2, 3, 99]}, {"env_id": "other"},
                                  {"reward_dtype": "float16"}])
def test_a_hand_edited_export_fails_its_checksum_on_import(cartpole, tmp_path, minari_root, capsys, edit):
    """mcquad's metadata of an exported dataset (dt, seeds, ...) is under a checksum with the rewards: an edited
    dt would scale every value of the imported set, under checksums of its own."""
    minari_io.export_minari(cartpole, DATASET)
    path = minari_root / DATASET / "data" / "metadata.json"
    raw = json.loads(path.read_text())
    info = json.loads(raw["mcquad"]) if isinstance(raw["mcquad"], str) else raw["mcquad"]
    info.update(edit)
    raw["mcquad"] = json.dumps(info) if isinstance(raw["mcquad"], str) else info
    path.write_text(json.dumps(raw))
    assert main(["import-minari", DATASET, "--out", str(tmp_path / "set"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fails its checksum" in err, err
    assert not (tmp_path / "set").exists()
