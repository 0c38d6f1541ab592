"""The command line: bad input gives one line on stderr and exit status 2, never a traceback."""

import subprocess
import sys

import numpy as np
import pytest

from mcquad import TrajectorySet
from mcquad.cli import main


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    rng = np.random.default_rng(0)
    TrajectorySet.from_list([rng.normal(size=200) for _ in range(5)]).save(root / "good")
    TrajectorySet.from_list([np.array([1.0, np.nan, 2.0])]).save(root / "nan")
    TrajectorySet.from_list([np.array([1.0, np.inf, 2.0])]).save(root / "inf")
    TrajectorySet.from_list([rng.normal(size=10)]).save(root / "corrupt")
    (root / "corrupt" / "rewards.npy").write_bytes(b"\x93NUMPY garbage")
    return root


BAD = [
    (["estimate", "{good}", "--method", "uniform", "--param", "0", "--budget", "100"], "h"),
    (["estimate", "{good}", "--method", "uniform", "--param", "2.5", "--budget", "100"], "h"),
    (["estimate", "{good}", "--param", "-1", "--budget", "100"], "tol"),
    (["estimate", "{good}", "--param", "nan", "--budget", "100"], "tol"),
    (["estimate", "{good}", "--param", "1", "--budget", "0"], "budget"),
    (["estimate", "{good}", "--param", "1", "--budget", "100", "--gamma", "1.5"], "gamma"),
    (["estimate", "{good}", "--param", "1", "--budget", "100", "--gamma", "0"], "gamma"),
    (["estimate", "{good}", "--param", "1", "--budget", "100", "--rule", "nope"], "rule"),
    (["estimate", "{good}", "--param", "1", "--budget", "100", "--accept", "nope"], "accept"),
    (["estimate", "{good}", "--method", "nope", "--param", "1", "--budget", "100"], "method"),
    (["estimate", "{nan}", "--param", "1", "--budget", "100"], "rewards"),
    (["estimate", "{inf}", "--param", "1", "--budget", "100"], "rewards"),
    (["estimate", "{missing}", "--param", "1", "--budget", "100"], "no trajectory set"),
    (["estimate", "{corrupt}", "--param", "1", "--budget", "100"], "checksum"),
    (["collect", "mcquad/Nope-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--out", "{new}"], "env"),
    (["collect", "mcquad/CartPole-v0", "--policy", "nope/x", "--n-starts", "2", "--out", "{new}"], "policy"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "0", "--out", "{new}"], "n-starts"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--refine", "0", "--out", "{new}"], "refine"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--env-kwarg", "horizon=5",
      "--out", "{new}"], "horizon"),
    (["sweep", "no-such-spec", "--out", "{new}"], "spec"),
    (["reproduce", "figure1", "--n-starts", "0", "--out", "{new}"], "n-starts"),
]


@pytest.mark.parametrize("argv, word", BAD, ids=[" ".join(a[:1] + a[2:5]) for a, _ in BAD])
def test_bad_input_exit_2(data, tmp_path, capsys, argv, word):
    argv = [a.format(good=data / "good", nan=data / "nan", inf=data / "inf", corrupt=data / "corrupt",
                     missing=data / "missing", new=tmp_path / "out") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_collect_refuses_to_overwrite_a_different_set(tmp_path, capsys):
    out = tmp_path / "set"
    argv = ["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "3", "--refine", "2",
            "--out", str(out), "--quiet"]
    assert main(argv) == 0
    before = (out / "meta.json").read_text()
    assert main(argv) == 0  # same spec: reused
    argv[5] = "4"
    assert main(argv) == 2 and "different run" in capsys.readouterr().err
    assert (out / "meta.json").read_text() == before
    assert main(argv + ["--force"]) == 0
    assert len(TrajectorySet.load(out)) == 4


def test_no_traceback_in_a_real_process(data):
    p = subprocess.run([sys.executable, "-m", "mcquad", "estimate", str(data / "good"), "--param", "-1",
                        "--budget", "10"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "tol" in p.stderr


def test_estimate_runs(data, capsys):
    assert main(["estimate", str(data / "good"), "--method", "uniform", "--param", "4", "--budget", "500",
                 "--trials", "5"]) == 0
    assert "mean |error|" in capsys.readouterr().out
