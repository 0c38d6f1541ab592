"""End to end: `mcquad reproduce figure1 --quick`, the sweep's resume, its guards and the report."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mcquad.cli import main
from mcquad.experiments.runner import RESULT_COLUMNS
from mcquad.experiments.spec import load_spec, parse_spec, shipped_specs


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig1") / "run"
    rc = main(["reproduce", "figure1", "--quick", "--out", str(out), "--quiet", "--jobs", "2"])
    assert rc == 0
    return out


def test_outputs(quick_run):
    for f in ("results.parquet", "manifest.json", "report.md", "figure1.png", "figure1.pdf", "summary.csv"):
        assert (quick_run / f).is_file(), f
    df = pd.read_parquet(quick_run / "results.parquet")
    assert list(df.columns) == RESULT_COLUMNS
    spec = load_spec("figure1", quick=True)
    n_params = sum(len(m.values) for m in spec.methods)
    assert len(df) == len(spec.envs) * n_params * len(spec.budget_multipliers) * spec.trials
    # budgets are respected and infeasible trials are NaN with M = 0
    assert (df["points_used"] <= df["budget"]).all()
    bad = df[~df["feasible"]]
    assert bad["estimate"].isna().all() and (bad["n_trajectories"] == 0).all()
    # uniform h=1 observes every point, so it is infeasible when a trajectory is longer than B
    manifest = json.loads((quick_run / "manifest.json").read_text())
    for env, s in manifest["envs"].items():
        u1 = df[(df["env"] == env) & (df["method"] == "uniform") & (df["param"] == 1)]
        small = u1[u1["budget"] < s["length_min"]]
        assert (~small["feasible"]).all()
        assert s["return_min"] <= s["true_value"] <= s["return_max"]


def test_report_states_the_figure1_claim_as_the_trials_give_it(quick_run):
    text = (quick_run / "report.md").read_text()
    df = pd.read_parquet(quick_run / "results.parquet")
    first = df[df["budget_multiplier"] == df["budget_multiplier"].min()]
    for env in ("CartPole", "MountainCar"):
        assert f"## {env}" in text
        # straight from the trials: a cell with an infeasible trial counts as an infinite error
        cells = first[first["env"] == env].groupby(["method", "param"]).agg(
            err=("abs_error", "mean"), ok=("feasible", "all"))
        err = cells["err"].where(cells["ok"], np.inf)
        worst_adaptive = err.loc["adaptive"][lambda e: e.index > 0].max()
        best_uniform = err.loc["uniform"][lambda e: e.index > 1].min()
        verdict = "holds" if worst_adaptive < best_uniform else "does not hold"
        section = text.split(f"## {env}")[1].split("\n## ")[0]
        line = next(x for x in section.splitlines() if x.startswith("Paper's Figure-1 claim"))
        assert line.endswith(f": {verdict}."), line
        assert f"{worst_adaptive:.3g}" in line and f"{best_uniform:.3g}" in line


def test_adaptive_needs_three_points_on_constant_rewards(quick_run):
    # Constant rewards: adaptive needs 3 points for any tol > 0, so it affords far more trajectories.
    df = pd.read_parquet(quick_run / "results.parquet")
    ad = df[(df["method"] == "adaptive") & (df["param"] > 0)]
    assert np.allclose(ad["mean_points"], 3)


def test_rerun_resumes_and_is_identical(quick_run, tmp_path):
    before = pd.read_parquet(quick_run / "results.parquet")
    parts = sorted((quick_run / "parts").rglob("*.parquet"))
    parts[0].unlink()  # as if killed before this job finished
    args = ["sweep", "figure1", "--quick", "--out", str(quick_run), "--quiet", "--engine", "serial"]
    assert main(args) == 0
    after = pd.read_parquet(quick_run / "results.parquet")
    pd.testing.assert_frame_equal(before, after)


def test_different_run_needs_force(quick_run, capsys):
    rc = main(["sweep", "figure1-smooth", "--quick", "--out", str(quick_run), "--quiet"])
    assert rc == 2
    assert "different run" in capsys.readouterr().err


def test_spec_grids():
    assert {"figure1", "figure1-smooth"} <= set(shipped_specs())
    spec = load_spec("figure1")
    assert spec.trials == 100 and spec.budget_multipliers == (1, 2, 5, 10, 20, 40)
    assert [e.n_starts for e in spec.envs] == [100, 100]
    env = {"id": "mcquad/CartPole-v0", "policy": "cartpole/drop", "n_starts": 2, "budget_base": 10}
    uniform = {"name": "uniform", "grid": {"base": 2, "k_start": 4, "k_stop": 47, "k_div": 4, "floor": True}}
    grid = parse_spec({"env": [env], "method": [uniform]})
    hs = grid.methods[0].values
    assert len(hs) == 41 and hs[0] == 2 and hs[-1] == 3444


def test_cli_help_runs():
    out = subprocess.run([sys.executable, "-m", "mcquad", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "reproduce" in out.stdout


def test_git_revision_names_the_checkout_and_whether_it_is_dirty():
    import re

    from mcquad.experiments.render import _revisions
    from mcquad.experiments.runner import git_revision

    rev = git_revision()
    if rev is not None:  # None outside a git checkout
        assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", rev)
    assert _revisions({"git_revision": "b", "git_revision_at_start": "a"}) == "a (collection) / b (sweep)"
    assert _revisions({"git_revision": "b", "git_revision_at_start": "b"}) == "b"
    assert _revisions({"git_revision": "b"}) == "b" and _revisions({}) == "n/a"
