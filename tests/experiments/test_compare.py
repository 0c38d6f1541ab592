"""End to end: `mcquad reproduce compare --quick` (every method, exact-value env, noisy rewards)."""

import json

import numpy as np
import pandas as pd
import pytest

from mcquad.cli import main
from mcquad.envs.linear import LinearQuadraticEnv
from mcquad.experiments.runner import RESULT_COLUMNS
from mcquad.experiments.spec import load_spec
from mcquad.trajectories import TrajectorySet


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "run"
    # serial: the quick jobs take milliseconds each, so worker start-up would dominate
    assert main(["reproduce", "compare", "--quick", "--out", str(out), "--quiet", "--engine", "serial"]) == 0
    return out, pd.read_parquet(out / "results.parquet"), json.loads((out / "manifest.json").read_text())


def test_every_method_on_every_env(run):
    out, df, manifest = run
    for f in ("report.md", "compare.png", "compare.pdf", "compare.csv", "summary.csv"):
        assert (out / f).is_file(), f
    assert list(df.columns) == RESULT_COLUMNS
    spec = load_spec("compare", quick=True)
    ran = [e for e in spec.envs if e.label in manifest["envs"]]
    # envs are left out only when their policy is not shipped
    left_out = {e.label for e in spec.envs} - set(manifest["envs"])
    assert set(manifest["spec"]["envs_left_out"]) == left_out
    assert {"CartPole-smooth", "LinearQuadratic", "CartPole-smooth-noisy"} <= set(manifest["envs"])
    for env in ran:
        assert set(df.loc[df["env"] == env.label, "method"]) == {m.label for m in spec.methods}
    assert len(df) == len(ran) * sum(len(m.values) for m in spec.methods) * len(spec.budget_multipliers) \
        * spec.trials
    assert (df["points_used"] <= df["budget"]).all()
    assert df.loc[~df["feasible"], "estimate"].isna().all()


def test_truths(run):
    out, df, manifest = run
    envs = manifest["envs"]
    # observation noise is not part of the value: the noisy variant has the clean truth
    assert envs["CartPole-smooth-noisy"]["true_value"] == envs["CartPole-smooth"]["true_value"]
    noisy = TrajectorySet.load(envs["CartPole-smooth-noisy"]["data"])
    assert noisy.meta["reward_noise"]["std"] == 0.2
    lq = next(e for e in load_spec("compare", quick=True).envs if e.label == "LinearQuadratic")
    assert envs["LinearQuadratic"]["truth"] == "exact"
    assert envs["LinearQuadratic"]["true_value"] == LinearQuadraticEnv.true_value_of(**lq.env_kwargs)
    assert TrajectorySet.load(envs["LinearQuadratic"]["data"]).dt == lq.env_kwargs["dt"]


def test_auto_choice_recorded(run):
    _, df, _ = run
    auto = df[df["method"] == "auto"]
    assert (auto["choice"].str.len() > 0).all()
    assert (df.loc[df["method"] != "auto", "choice"] == "").all()


def test_report(run):
    out, df, _ = run
    text = (out / "report.md").read_text()
    for env in ("CartPole-smooth", "LinearQuadratic", "CartPole-smooth-noisy"):
        assert f"## {env}" in text
    n_envs = len(json.loads((out / "manifest.json").read_text())["envs"])
    assert text.count("### Targets") == n_envs and text.count("### What auto chose") == n_envs
    assert "auto within 1.5×" in text and "Best new method ≤ 0.5×" in text
    rows = pd.read_csv(out / "compare.csv")
    assert rows["mean_points"].notna().all()  # points per trajectory for every method


def _oracle_best(df):
    """Straight from the trials: per (env, budget, method) the smallest mean |error| over the
    parameters whose every trial was feasible."""
    cells = df.groupby(["env", "budget", "method", "param"]).agg(err=("abs_error", "mean"),
                                                                 ok=("feasible", "all"))
    return cells[cells["ok"]].groupby(["env", "budget", "method"])["err"].min()


def test_compare_ratios_match_the_trials(run):
    out, df, _ = run
    best = _oracle_best(df)
    rows = pd.read_csv(out / "compare.csv").set_index(["env", "budget", "method"])
    assert set(rows.index) == set(best.index)
    assert np.allclose(rows["mean_abs_error"], best.reindex(rows.index), rtol=1e-12, atol=0)
    by = best.unstack("method")
    uniform = by["uniform"]
    adaptive = by[["adaptive", "adaptive-coarse"]].min(axis=1)
    oracle = by.drop(columns=["auto"]).min(axis=1)
    for col, base in (("ratio_uniform", uniform), ("ratio_adaptive", adaptive), ("ratio_oracle", oracle)):
        expect = best / base.reindex(best.index.droplevel("method")).to_numpy()
        assert np.allclose(rows[col], expect.reindex(rows.index), rtol=1e-12, atol=0, equal_nan=True), col


def test_roles_come_from_declared_properties(run):
    from mcquad.experiments.render import roles

    _, df, _ = run
    r = roles(df)
    assert r.paper == ("uniform", "adaptive", "adaptive-coarse") and r.paper_uniform == ("uniform",)
    assert r.paper_adaptive == ("adaptive", "adaptive-coarse") and r.tuned == ("auto",)
    assert r.budgeted == ("shared", "mlmc", "auto")
    assert set(r.adaptive) == set(r.labels) - {"uniform", "uniform-simpson"}


def test_the_report_follows_the_declared_kind_not_the_name(run, tmp_path):
    import shutil

    from mcquad.experiments.render import render
    from mcquad.outputs import mark

    out, _, manifest = run
    for kind, name in (("compare", "mine"), ("sweep", "compare-mine")):
        d = tmp_path / kind
        d.mkdir()
        mark(d, "sweep")  # plot writes only into a directory marked as a sweep of mcquad's
        shutil.copy(out / "results.parquet", d)
        (d / "manifest.json").write_text(json.dumps({**manifest, "report": kind, "name": name}))
        render(d, n_boot=50)
        text = (d / "report.md").read_text()
        assert ("### Targets" in text) == (kind == "compare")
        assert (d / ("compare.png" if kind == "compare" else "compare-mine.png")).is_file()
