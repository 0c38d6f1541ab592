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
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--refine", "0",
      "--out", "{new}"], "refine"),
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


HUGE = str(10**30)
ONE_LINE_2 = [
    # argparse's own errors: one line, not a usage block
    (["estimate"], "required"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "x", "--out", "{new}"],
     "n-starts"),
    (["estimate", "{good}", "--param", "1", "--budget", "10", "--nope"], "unrecognized"),
    (["nope"], "invalid choice"),
    # options a method does not take
    *[(["estimate", "{good}", "--method", m, "--param", "2", "--budget", "100", "--accept", "coarse"],
       "accept")
      for m in ("uniform", "global", "causal")],
    # global's max_points must be an integer, never truncated
    (["estimate", "{good}", "--method", "global", "--param", "nan", "--budget", "100"], "max_points"),
    (["estimate", "{good}", "--method", "global", "--param", "inf", "--budget", "100"], "max_points"),
    (["estimate", "{good}", "--method", "global", "--param", "8.7", "--budget", "100"], "max_points"),
    # integers beyond any sensible (or representable) size
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", HUGE, "--out", "{new}"],
     "n-starts"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--horizon", HUGE,
      "--out", "{new}"], "horizon"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--seed0", HUGE,
      "--out", "{new}"], "seed0"),
    (["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2",
      "--seed0", str(2**63 - 1), "--out", "{new}"], "seed0"),
    (["estimate", "{good}", "--param", "1", "--budget", HUGE], "budget"),
    (["estimate", "{good}", "--param", "1", "--budget", str(2**62)], "budget"),
    (["estimate", "{good}", "--param", "1", "--budget", "100", "--trials", HUGE], "trials"),
    (["sweep", "figure1", "--jobs", HUGE, "--out", "{new}"], "jobs"),
    (["reproduce", "figure1", "--n-starts", HUGE, "--out", "{new}"], "n-starts"),
]


@pytest.mark.parametrize("argv, word", ONE_LINE_2, ids=[" ".join(a[:1] + a[2:6])[:60] for a, _ in ONE_LINE_2])
def test_user_mistakes_are_one_line_exit_2(data, tmp_path, capsys, argv, word):
    argv = [a.format(good=data / "good", new=tmp_path / "out") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and "usage:" not in err, err
    assert not (tmp_path / "out").exists()


def test_global_accepts_a_huge_integral_point_budget(data, capsys):
    # 1e300 points is no limit at all: every sample is observed
    assert main(["estimate", str(data / "good"), "--method", "global", "--param", "1e300", "--budget", "1000",
                 "--trials", "3"]) == 0
    assert "points per trajectory   200" in capsys.readouterr().out


def test_argparse_errors_are_one_line_in_a_real_process():
    p = subprocess.run([sys.executable, "-m", "mcquad", "estimate", "x", "--budget", "ten"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--budget" in p.stderr, p.stderr


@pytest.mark.parametrize("command", ["collect", "estimate", "sweep", "plot", "reproduce", "train-dau",
                                     "export-policy", "export-minari", "import-minari"])
def test_every_command_takes_quiet(command):
    from mcquad.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert "--quiet" in sub.choices[command]._option_string_actions


def test_estimate_and_plot_run_with_quiet(data, tmp_path, capsys):
    argv = ["estimate", str(data / "good"), "--param", "1", "--budget", "500", "--trials", "3", "--quiet"]
    assert main(argv) == 0
    assert main(["plot", str(tmp_path), "--quiet"]) == 2  # parsed; refused only for holding no sweep
    assert "not a sweep output of mcquad" in capsys.readouterr().err


USER_CODE = '''
import numpy as np

def nan_policy(obs, t=None):
    return np.full(np.shape(obs)[:-1] + (1,), np.nan)

def raising_policy(obs, t=None):
    raise RuntimeError("the policy exploded")
'''


@pytest.mark.parametrize("env", ["mcquad/CartPole-v0", "Pendulum-v1"])
@pytest.mark.parametrize("fn, says", [("nan_policy", "non-finite action (nan)"),
                                      ("raising_policy", "raised RuntimeError: the policy exploded")])
def test_a_failing_policy_is_one_line_naming_it_and_writes_nothing(tmp_path, capsys, env, fn, says):
    (tmp_path / "mine.py").write_text(USER_CODE)
    argv = ["collect", env, "--policy", f"{tmp_path / 'mine.py'}:{fn}", "--n-starts", "2", "--horizon", "20",
            "--engine", "serial", "--quiet", "--out", str(tmp_path / "set")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and fn in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.py"]  # no set, no .partial, no lock
    assert main(argv + ["--traceback"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback") == (fn == "raising_policy") and says in err.splitlines()[-1]


EVAL_CODE = '''
import numpy as np

def zero(obs, t=None):
    return np.zeros(np.shape(obs)[:-1] + (1,))

def nan_policy(obs, t=None):
    return np.full(np.shape(obs)[:-1] + (1,), np.nan)

def raising_policy(obs, t=None):
    raise RuntimeError("the policy exploded")

def words(obs, action, next_obs):
    return ["abc"] * len(obs)

def raising_reward(obs, action, next_obs):
    raise ZeroDivisionError("the reward exploded")

def nan_reward(obs, action, next_obs):
    return np.full(len(obs), np.nan)
'''


@pytest.mark.parametrize("extra, says", [
    (["--policy", "{d}/mine.py:nan_policy"], "non-finite action"),
    (["--policy", "{d}/mine.py:raising_policy"],
     "raised RuntimeError on observations of shape (3,) from env 'Pendulum-v1': the policy exploded"),
    (["--policy", "{d}/mine.py:zero", "--reward", "{d}/mine.py:words"], "not numbers"),
    (["--policy", "{d}/mine.py:zero", "--reward", "{d}/mine.py:raising_reward"],
     "raised ZeroDivisionError: the reward exploded"),
    (["--policy", "{d}/mine.py:zero", "--reward", "{d}/mine.py:nan_reward"], "non-finite reward"),
    (["--policy", "{d}/mine.py:zero", "--env-kwargs", "g=abc"], "with env kwargs {'g': 'abc'} raised TypeError"),
    (["--policy", "{d}/mine.py:zero", "--env-kwargs", "render_mode=7"], "raised AttributeError"),
    (["--policy", "{d}/mine.py:zero", "--method", "uniform", "--param", "nan"], "must be an integer"),
    (["--policy", "{d}/mine.py:zero", "--method", "global", "--param", "inf"], "must be an integer"),
    (["--policy", "{d}/mine.py:zero", "--seed", "99999999999999999999999"], "seed"),
])
def test_user_code_and_bad_values_in_evaluate_are_one_line(tmp_path, capsys, extra, says):
    (tmp_path / "mine.py").write_text(EVAL_CODE)
    argv = ["evaluate", "Pendulum-v1", "--budget", "60", "--horizon", "20", "--quiet"]
    argv += [a.format(d=tmp_path) for a in extra]
    if "--method" not in argv:
        argv += ["--method", "uniform", "--param", "2"]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "WARN" not in line and "logger.warn" not in line]
    assert len(err) == 1 and says in err[0] and "Traceback" not in err[0], err


def test_a_budget_beyond_memory_is_refused_before_allocating(data, capsys, monkeypatch):
    from mcquad import memory

    argv = ["estimate", str(data / "good"), "--method", "uniform", "--param", "1", "--trials", "2"]
    assert main(argv + ["--budget", str(2**40)]) == 2  # the largest accepted budget: terabytes per trial
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "of memory" in err and "budget 1,099,511,627,776" in err
    monkeypatch.setattr(memory, "available_memory", lambda: 10**6)  # a machine with 1 MB to spare
    assert main(argv + ["--budget", str(10**8)]) == 2  # 40 MB of draws
    assert "1 MB is available" in capsys.readouterr().err
    monkeypatch.undo()
    assert main(argv + ["--budget", "500"]) == 0


@pytest.mark.parametrize("option", ["--budget", "--horizon"])
def test_evaluate_integer_options_beyond_their_range_are_one_line(capsys, option):
    argv = ["evaluate", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--budget", "100", "--quiet"]
    assert main(argv + [option, "99999999999999999999999"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err and "must be an integer in" in err


@pytest.mark.parametrize("name, content, says", [
    ("dau/../../../evil", b"", "--name must look like dau/ENV"),
    ("dau/..", b"", "'..' cannot be a file name"),
    ("dau/Hopper", b"", "cannot read the checkpoint"),  # empty: torch's EOFError was a traceback
    ("dau/Hopper", b"not a checkpoint", "cannot read the checkpoint"),
])
def test_export_policy_names_stay_in_the_weights_and_bad_checkpoints_are_one_line(tmp_path, capsys, name,
                                                                                  content, says):
    pytest.importorskip("torch")
    from mcquad.policies import WEIGHTS_DIR

    ck = tmp_path / "best.pt"
    ck.write_bytes(content)
    before = sorted(WEIGHTS_DIR.parents[2].rglob("*.npz"))  # src/: where "../../../evil" led
    assert main(["export-policy", str(ck), "--name", name]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err, err
    assert sorted(WEIGHTS_DIR.parents[2].rglob("*.npz")) == before


def test_many_trials_show_a_progress_bar_of_their_trials(data, capsys):
    """10^4 trials (and their probes) take seconds to minutes: a bar counts them; --quiet hides it."""
    from mcquad.cli.data import PROGRESS_TRIALS

    argv = ["estimate", str(data / "good"), "--method", "uniform", "--param", "4", "--budget", "200",
            "--trials", str(PROGRESS_TRIALS)]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "trials:" in err and f"/{2 * PROGRESS_TRIALS}" in err and "mean estimate" in out
    assert main(argv + ["--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_refine_given_twice_with_two_values_is_one_line(tmp_path, capsys):
    """--refine 2 silently overrode --env-kwarg refine=-1 (a set collected at a refine the user did not ask)."""
    argv = ["collect", "mcquad/CartPole-v0", "--policy", "cartpole/drop", "--n-starts", "2", "--engine", "serial",
            "--quiet", "--out", str(tmp_path / "set")]
    assert main(argv + ["--refine", "2", "--env-kwarg", "refine=-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "disagree" in err and not (tmp_path / "set").exists()
    assert main(argv + ["--refine", "2", "--env-kwarg", "refine=2"]) == 0
