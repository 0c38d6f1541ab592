"""The SAC trainer (Stable-Baselines3): a short run writes its checkpoints and log, resumes, and
its exported actor is SB3's deterministic action, read without torch by MLPPolicy."""

import csv

import numpy as np
import pytest

pytest.importorskip("torch")
SAC = pytest.importorskip("stable_baselines3").SAC

from mcquad.cli import main  # noqa: E402
from mcquad.dau import sac  # noqa: E402
from mcquad.errors import DataError, OutputExists  # noqa: E402
from mcquad.policies.mlp import load_npz  # noqa: E402


def test_short_run_resumes_and_exports_the_deterministic_action(tmp_path):
    run = tmp_path / "run"
    sac.train("Pusher", run, steps=200, learning_starts=50, eval_every=100, eval_episodes=1, quiet=True)
    rows = list(csv.DictReader(open(run / "log.csv")))
    assert [int(r["step"]) for r in rows] == [100, 200]
    assert {"last.zip", "replay.pkl", "best.zip", "config.json"} <= {p.name for p in run.iterdir()}
    assert sorted(p.name for p in (run / "snapshots").iterdir()) == ["000000100.zip", "000000200.zip"]
    with pytest.raises(OutputExists):
        sac.train("Pusher", run, steps=300, quiet=True)
    sac.train("Pusher", run, steps=300, eval_every=100, eval_episodes=1, resume=True, quiet=True)
    assert [int(r["step"]) for r in csv.DictReader(open(run / "log.csv"))] == [100, 200, 300]
    assert SAC.load(run / "last.zip").num_timesteps == 300

    out = tmp_path / "Pusher.npz"
    assert main(["export-policy", str(run / "snapshots" / "000000300.zip"), "--name", "dau/Pusher",
                 "--out", str(out)]) == 0
    policy, model = load_npz(out), SAC.load(run / "snapshots" / "000000300.zip", device="cpu")
    assert policy.env_id == "Pusher-v5" and not policy.layer_norm
    obs = np.random.default_rng(0).normal(size=(40, 23)) * 2
    np.testing.assert_allclose(policy(obs), model.predict(obs, deterministic=True)[0], atol=2e-6)
    np.testing.assert_array_equal(policy(obs[7:8]), policy(obs)[7:8])  # batch invariant


def test_resume_without_a_run_and_export_without_its_config_are_one_line_errors(tmp_path):
    with pytest.raises(DataError, match="no .*last.zip"):
        sac.train("Pusher", tmp_path / "none", steps=10, resume=True)
    SAC("MlpPolicy", "Pendulum-v1", device="cpu").save(tmp_path / "alone.zip")
    with pytest.raises(DataError, match="no config.json"):
        sac.export_npz(tmp_path / "alone.zip", "dau/Pendulum", tmp_path / "p.npz")
