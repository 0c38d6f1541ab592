"""SIGKILL a real ``mcquad sweep`` / ``mcquad collect`` mid-run, rerun it, and get what an uninterrupted
run gives.

Each run is small but has enough jobs (sweep parameter values, collection
chunks) that the kill lands after some are written and before all are.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcquad.collect import collect
from mcquad.experiments.runner import run_sweep
from mcquad.experiments.spec import load_spec
from mcquad.trajectories import TrajectorySet

MCQUAD = str(Path(sys.executable).parent / "mcquad")
N_VALUES = 20

SLOW = f"""
name = "slow"
seed = 1
trials = 60
budget_multipliers = [1, 2, 5, 10, 20]

[[env]]
id = "mcquad/CartPole-v0"
label = "CartPole"
policy = "cartpole/drop"
n_starts = 10
budget_base = 300
env_kwargs = {{ refine = 4 }}

[[method]]
name = "uniform"
values = {list(range(1, N_VALUES + 1))}
"""

COLLECT = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=600, env_kwargs={"refine": 40})
N_CHUNKS = 6  # n_starts / the CartPole default chunk size of 100


def _kill_when(cmd: list[str], ready, timeout: float = 120) -> None:
    """Start ``cmd``, SIGKILL it as soon as ``ready()`` is true; fail if it finished first."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + timeout
    try:
        while not ready():
            if proc.poll() is not None:
                pytest.fail(f"the run ended (status {proc.returncode}) before it could be killed: "
                            f"{proc.stderr.read().decode()[-500:]}")
            if time.monotonic() > deadline:
                pytest.fail("the run made no progress before the timeout")
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def _files(d: Path, pattern: str) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in d.glob(pattern)} if d.is_dir() else {}


def test_sweep_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path):
    spec_file = tmp_path / "slow.toml"
    spec_file.write_text(SLOW)
    out = tmp_path / "out"
    parts = out / "parts" / "CartPole" / "uniform"
    cmd = [MCQUAD, "sweep", str(spec_file), "--out", str(out), "--engine", "serial", "--quiet"]

    _kill_when(cmd, lambda: len(_files(parts, "*.parquet")) >= 3)
    done = _files(parts, "*.parquet")
    assert 3 <= len(done) < N_VALUES, "the kill did not land mid-run"
    assert not (out / "results.parquet").exists()
    for name in done:  # every part left behind is whole
        assert len(pd.read_parquet(parts / name)) > 0

    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    after = _files(parts, "*.parquet")
    assert len(after) == N_VALUES
    assert {k: after[k] for k in done} == done, "finished parts were recomputed instead of skipped"

    reference = run_sweep(load_spec(spec_file), tmp_path / "uninterrupted", engine="serial", progress=False)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), reference, check_exact=True)


def test_collect_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path):
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    cmd = [MCQUAD, "collect", COLLECT["env_id"], "--policy", COLLECT["policy"],
           "--n-starts", str(COLLECT["n_starts"]), "--refine", str(COLLECT["env_kwargs"]["refine"]),
           "--engine", "serial", "--quiet", "--out", str(out)]

    _kill_when(cmd, lambda: len(_files(partial, "chunk-*[0-9].npz")) >= 2)
    done = _files(partial, "chunk-*[0-9].npz")
    assert 2 <= len(done) < N_CHUNKS, "the kill did not land mid-run"
    assert not out.exists()

    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert not partial.exists()  # cleaned up once the set is whole
    resumed = TrajectorySet.load(out)

    reference = collect(**COLLECT, engine="serial", progress=False)
    assert resumed.rewards.dtype == reference.rewards.dtype
    assert resumed.rewards.tobytes() == reference.rewards.tobytes()
    assert np.array_equal(resumed.offsets, reference.offsets)
    assert np.array_equal(resumed.seeds, reference.seeds)
    assert resumed.meta["spec"] == reference.meta["spec"]


def test_collect_resume_skips_finished_chunks(tmp_path, monkeypatch):
    """In process: chunks already on disk are not simulated again (counted via the env's simulator)."""
    from mcquad.envs.classic import CartPoleEnv

    kw = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=6, env_kwargs={"refine": 2},
              chunk_size=2, engine="serial", progress=False)
    full = collect(**kw)
    out = tmp_path / "set"
    partial = tmp_path / "set.partial"
    calls = []
    real = CartPoleEnv.rollout_batch.__func__

    def counting(cls, seeds, *a, **k):
        calls.append(list(seeds))
        if len(calls) == 2:
            raise KeyboardInterrupt  # the "crash", after the first chunk was written
        return real(cls, seeds, *a, **k)

    monkeypatch.setattr(CartPoleEnv, "rollout_batch", classmethod(counting))
    with pytest.raises(KeyboardInterrupt):
        collect(**kw, out=out)
    assert len(list(partial.glob("chunk-*[0-9].npz"))) == 1
    calls.clear()
    def counted(cls, s, *a, **k):
        calls.append(list(s))
        return real(cls, s, *a, **k)

    monkeypatch.setattr(CartPoleEnv, "rollout_batch", classmethod(counted))
    resumed = collect(**kw, out=out)
    assert calls == [[2, 3], [4, 5]]
    assert resumed.rewards.tobytes() == full.rewards.tobytes()


def test_mujoco_collect_resumes_under_its_step_progress_bar(tmp_path, monkeypatch):
    """The serial MuJoCo path (one bar in steps) skips chunks on disk and reports every step once."""
    from mcquad.envs.mujoco import HopperEnv

    kw = dict(env_id="mcquad/Hopper-v0", policy="dau/Hopper", n_starts=6, horizon=40, chunk_size=2,
              engine="serial", progress=False)
    full = collect(**kw)
    out, real, calls = tmp_path / "set", HopperEnv.rollout_batch.__func__, []

    def counting(cls, seeds, policy, *, on_steps=None, **k):
        calls.append((list(seeds), on_steps is not None))
        if len(calls) == 2 and not resumed:
            raise KeyboardInterrupt
        return real(cls, seeds, policy, on_steps=on_steps, **k)

    monkeypatch.setattr(HopperEnv, "rollout_batch", classmethod(counting))
    resumed = False
    with pytest.raises(KeyboardInterrupt):
        collect(**kw, out=out)
    calls.clear()
    resumed = True
    again = collect(**kw, out=out)
    assert calls == [([2, 3], True), ([4, 5], True)]
    assert again.rewards.tobytes() == full.rewards.tobytes()


POLICY_V1 = """
import numpy as np

def act(obs, t=None):
    return np.zeros(len(obs), dtype=np.int64)  # always push left

act.batched = True
"""
POLICY_V2 = POLICY_V1.replace("np.zeros(len(obs), dtype=np.int64)  # always push left",
                              "(np.asarray(obs)[:, 2] > 0).astype(np.int64)  # push under the pole")


def test_editing_a_policy_file_recollects_and_recomputes_on_resume(tmp_path):
    from mcquad.testing.specs import cartpole_sweep

    policy = tmp_path / "my_policy.py"
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(cartpole_sweep("edited", trials=3, n_starts=4, budget_base=200, refine=2,
                                        policy=f"{policy}:act", methods=[{"name": "uniform", "values": [1, 4]}]))
    out, data = tmp_path / "out", tmp_path / "data"
    policy.write_text(POLICY_V1)
    first = run_sweep(load_spec(spec_path), out, data_dir=data, engine="serial", progress=False)
    policy.write_text(POLICY_V2)  # same spec text, other behaviour
    second = run_sweep(load_spec(spec_path), out, data_dir=data, engine="serial", progress=False)
    assert len(list(data.iterdir())) == 2  # collected again under the new file's digest
    assert first["true_value"].iloc[0] != second["true_value"].iloc[0]
    fresh = run_sweep(load_spec(spec_path), tmp_path / "fresh", data_dir=data, engine="serial", progress=False)
    keys = ["method", "param", "budget", "trial"]
    pd.testing.assert_frame_equal(second.sort_values(keys).reset_index(drop=True),
                                  fresh.sort_values(keys).reset_index(drop=True))  # no stale part reused


def test_a_part_is_reused_only_on_the_data_it_was_computed_on(tmp_path):
    from mcquad.experiments.runner import DATA_KEY, _job, _part_done, data_digest

    rng = np.random.default_rng(0)
    a = TrajectorySet.from_list([rng.normal(1, 0.1, 50) for _ in range(6)])
    b = TrajectorySet.from_list([r[::-1].copy() for r in a])  # other data, the same true value
    for name, ts in (("a", a), ("b", b)):
        ts.save(tmp_path / name)
    a, b = (TrajectorySet.load(tmp_path / n) for n in "ab")
    assert data_digest(a) != data_digest(b)
    item = dict(env="E", env_id="x", data=str(tmp_path / "a"), method="uniform", method_name="uniform",
                options={}, value=4, gamma=1.0, budgets=[100], multipliers=[1], trials=3, seed=0,
                true_value=1.0, part=str(tmp_path / "p.parquet"), data_digest=data_digest(a))
    part = Path(_job(item))
    import pyarrow.parquet as pq

    assert pq.read_schema(part).metadata[DATA_KEY].decode() == data_digest(a)
    assert _part_done(part, item)
    assert not _part_done(part, {**item, "data": str(tmp_path / "b"), "data_digest": data_digest(b)})
    pd.read_parquet(part).to_parquet(part, index=False)  # a part written before digests were recorded
    assert _part_done(part, {**item, "data_digest": data_digest(b)})  # judged by its true value alone


def _interrupted_after_two_chunks(kw, out, monkeypatch):
    """Collect ``kw`` into ``out`` until the third chunk, as a crash would leave it: two finished chunks."""
    from mcquad.envs.classic import CartPoleEnv

    real, calls = CartPoleEnv.rollout_batch.__func__, []

    def crashing(cls, seeds, *a, **k):
        calls.append(list(seeds))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(cls, seeds, *a, **k)

    monkeypatch.setattr(CartPoleEnv, "rollout_batch", classmethod(crashing))
    with pytest.raises(KeyboardInterrupt):
        collect(**kw, out=out)
    monkeypatch.undo()


@pytest.mark.parametrize("damage", ["truncated", "flipped byte", "emptied", "other lengths", "nan reward"])
def test_a_damaged_chunk_is_discarded_with_a_notice_and_recollected(tmp_path, monkeypatch, capsys, damage):
    """A damaged finished chunk in OUT.partial (a disk error, a kill the rename did not cover, an edit) is
    deleted with one line naming it and collected again: the set equals an uninterrupted collection, and a
    file of the user's in OUT.partial is left where it was."""
    kw = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=6, env_kwargs={"refine": 2},
              chunk_size=2, engine="serial", progress=False)
    full = collect(**kw)
    out, partial = tmp_path / "set", tmp_path / "set.partial"
    _interrupted_after_two_chunks(kw, out, monkeypatch)
    chunk = partial / "chunk-00001-2.npz"
    data = chunk.read_bytes()
    if damage == "truncated":
        chunk.write_bytes(data[: len(data) // 2])
    elif damage == "flipped byte":
        i = data.index(b"rewards.npy") + 200  # inside the rewards' stored bytes: the zip CRC catches it
        chunk.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
    elif damage == "emptied":
        chunk.write_bytes(b"")
    else:
        with np.load(chunk) as z:
            lengths, rewards = z["lengths"], z["rewards"].copy()
        if damage == "other lengths":
            lengths = lengths[:1]
        else:
            rewards[3] = np.nan
        np.savez(chunk, lengths=lengths, rewards=rewards)
    (partial / "notes.txt").write_text("mine")
    capsys.readouterr()
    resumed = collect(**kw, out=out)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "discarded the damaged chunk 'chunk-00001-2.npz'" in err, err
    assert resumed.rewards.tobytes() == full.rewards.tobytes()
    assert np.array_equal(resumed.offsets, full.offsets)
    assert (partial / "notes.txt").read_text() == "mine" and not (partial / "chunk-00000-2.npz").exists()


def test_a_chunk_that_would_not_fit_in_memory_is_collected_in_smaller_ones(tmp_path, monkeypatch):
    """A long horizon is streamed in chunks sized to the memory (a start's rewards do not depend on its chunk),
    bit for bit the set of the default chunks; one trajectory per worker that does not fit is one line."""
    from mcquad import memory
    from mcquad.collect import STEP_BYTES
    from mcquad.errors import InvalidArgument

    kw = dict(env_id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=5, env_kwargs={"refine": 2},
              horizon=400, engine="serial", progress=False)
    full = collect(**kw)
    monkeypatch.setattr(memory, "available_memory", lambda: 2 * 2 * STEP_BYTES * 400)  # two starts per chunk
    small = collect(**kw, out=tmp_path / "set")
    assert small.rewards.tobytes() == full.rewards.tobytes() and np.array_equal(small.offsets, full.offsets)
    monkeypatch.setattr(memory, "available_memory", lambda: 10**6)
    with pytest.raises(InvalidArgument, match=r"a trajectory of 1,000,000,000 fine steps .* needs about 22\.4 GB"):
        collect(**{**kw, "horizon": 10**9}, out=tmp_path / "big")
    assert not (tmp_path / "big").exists() and not (tmp_path / "big.partial").exists()
