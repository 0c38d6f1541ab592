"""The interval of every estimate (estimator.interval, DESIGN.md "Intervals"): the Student-t part
against scipy, coverage against known values where the quadrature bias is known, a zero-variance
run, and the sweep's estimates unchanged beside it."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.estimator import (
    Probe,
    budgeted_trials,
    interval,
    probe,
    reference_points,
    reference_table,
    trial_generators,
)
from mcquad.trajectories import TrajectorySet


def _curves(S=60, L=2001, seed=0):
    """S analytic reward curves ``a_s + b_s sin(w t)``: every quadrature bias is a known integral."""
    rng = np.random.default_rng(seed)
    t = np.arange(L)
    a, b, w = rng.normal(5, 0.01, S), rng.uniform(0.9, 1.1, S), 2 * np.pi / 900
    return TrajectorySet.from_list([a[s] + b[s] * np.sin(w * t) ** 2 for s in range(S)])


def _trials(ts, vals, costs, budget, n_trials, key):
    tr = budgeted_trials(vals, costs, budget, trial_generators(n_trials, key, budget))
    ref = reference_table(ts, float(np.mean(costs)))
    pr = probe([((1.0, vals, costs),)] * n_trials, ref, trial_generators(n_trials, key, budget, "probe"))
    return tr, pr


def test_mc_interval_is_students_t():
    x = np.random.default_rng(1).normal(3, 2, 40)
    iv = interval(x.mean(), x.std(ddof=1), len(x), kind="mc")
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert iv.low == pytest.approx(lo, rel=1e-12) and iv.high == pytest.approx(hi, rel=1e-12)
    assert iv.quad_term == 0 and iv.correction == 0


def test_mc_only_interval_fails_at_few_points_and_the_total_one_holds():
    """Uniform h = 500 on the curves: 5 points per trajectory, a bias many Monte-Carlo errors wide."""
    ts = _curves()
    v = float(q.full_many(ts).mean())
    vals, costs = q.uniform_many(ts, 500)
    bias = float(vals.mean() - v)
    tr, pr = _trials(ts, vals, costs, 3000, 200, "few")
    mc = interval(tr.estimate, tr.std, tr.n_trajectories, kind="mc")
    tot = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr)
    assert abs(bias) > 5 * np.median(mc.mc_half_width)  # the setting the Student-t interval misses
    assert mc.covers(v).mean() < 0.1
    assert tot.covers(v).mean() >= 0.9
    np.testing.assert_array_equal(tot.mc_half_width, mc.half_width)
    assert np.all(tot.half_width >= mc.half_width)
    # the probe's bias estimate is centred on the known bias
    assert abs(np.mean(pr.bias) - bias) < 3 * np.std(pr.bias) / np.sqrt(len(pr.bias))
    corr = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr, correct=True)
    assert corr.covers(v).mean() >= 0.9 and np.median(corr.half_width) < np.median(tot.half_width)
    np.testing.assert_allclose(corr.value, tr.estimate - pr.bias)


def test_total_interval_is_nominal_where_there_is_no_bias():
    """Uniform h = 1 is the fine-grid value itself: the total interval is the Student-t one's size."""
    ts = _curves(seed=2)
    v = float(q.full_many(ts).mean())
    vals, costs = q.uniform_many(ts, 1)
    tr, pr = _trials(ts, vals, costs, 40000, 300, "exact")
    np.testing.assert_allclose(pr.bias, 0, atol=1e-9)  # the reference observed them whole
    assert np.all(pr.residual == 0)
    tot = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr)
    assert 0.9 <= tot.covers(v).mean() <= 0.99
    np.testing.assert_allclose(tot.half_width, tot.mc_half_width, rtol=0.05)


def test_zero_variance_run_keeps_the_quadrature_term():
    """Every trajectory alike: s = 0, and the Student-t interval has width 0 and misses the value."""
    r = 1 + np.sin(np.linspace(0, 9, 3001)) ** 2
    ts = TrajectorySet.from_list([r] * 10)
    v = q.full(r)
    vals, costs = q.uniform_many(ts, 1000)
    tr, pr = _trials(ts, vals, costs, 100, 5, "zero")
    mc = interval(tr.estimate, tr.std, tr.n_trajectories, kind="mc")
    tot = interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr)
    assert np.all(mc.half_width == 0) and not mc.covers(v).any()
    assert np.all(tot.quad_term > 0) and tot.covers(v).all()


def test_reference_level():
    assert reference_points(3, 10**6) == 257 and reference_points(100, 10**6) == 800
    assert reference_points(100, 500) == 500
    ts = _curves(S=5, L=300)
    ref = reference_table(ts, 9)
    assert np.all(ref.residual != 0) and np.all(ref.costs == 257)  # 257 points do not cover 300: ...
    ts = _curves(S=5, L=200)  # ... but here every trajectory is observed whole: the fine-grid value
    ref = reference_table(ts, 9)
    np.testing.assert_allclose(ref.values, q.full_many(ts), rtol=1e-13)
    assert np.all(ref.residual == 0) and np.all(ref.costs == 200)


def test_bad_arguments():
    with pytest.raises(InvalidArgument, match="interval must be one of"):
        interval(1.0, 1.0, 10, kind="bootstrap")
    with pytest.raises(InvalidArgument, match="needs a bias probe"):
        interval(1.0, 1.0, 10)
    with pytest.raises(InvalidArgument, match="confidence"):
        interval(1.0, 1.0, 10, kind="mc", confidence=1.5)
    with pytest.raises(InvalidArgument, match="correct=True"):
        interval(1.0, 1.0, 10, kind="mc", correct=True)
    one = interval(1.0, np.nan, 1, probe=Probe(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), 8))
    assert one.half_width == np.inf and one.covers(123.0)  # no variance from one trajectory


def test_sweep_estimates_are_unchanged_beside_the_interval(tmp_path):
    """The interval's probe draws with generators of its own: every method's estimates are those of
    the estimator alone (a per-start method's: ``budgeted_trials`` on its table, drawn as ever)."""
    from mcquad.experiments.runner import run_sweep
    from mcquad.experiments.spec import parse_spec

    env = dict(id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=6, budget_base=300,
               env_kwargs={"refine": 4, "reward": "smooth"})
    spec = parse_spec({"name": "bits", "trials": 4, "budget_multipliers": [1, 3], "env": [env],
                       "method": [{"name": "uniform", "values": [1, 16]},
                                  {"name": "global", "values": [5]},
                                  {"name": "mlmc", "values": [3], "fine_points": 9}]})
    df = run_sweep(spec, tmp_path / "out", engine="serial", progress=False)
    ts = TrajectorySet.load(next((tmp_path / "out" / "data").glob("CartPole-*")))
    for (m, value), g in df[df["method"].isin(["uniform", "global"])].groupby(["method", "param"]):
        fn = q.uniform_many if m == "uniform" else (lambda t, p: q.global_adaptive_many(t, max_points=p))
        vals, costs = fn(ts, int(value))
        for b, gb in g.groupby("budget"):
            tr = budgeted_trials(vals, costs, int(b), trial_generators(4, 0, "CartPole", m, int(value), int(b)))
            np.testing.assert_array_equal(gb["estimate"].to_numpy(), tr.estimate)
    from mcquad.experiments.methods.mlmc import mlmc_trials

    g = df[df["method"] == "mlmc"]
    for b, gb in g.groupby("budget"):
        res = mlmc_trials(ts, 3, int(b), trial_generators(4, 0, "CartPole", "mlmc", 3, int(b)), dt=ts.dt,
                          gamma=1.0, fine_points=9)
        np.testing.assert_array_equal(gb["estimate"].to_numpy(), res.trials.estimate)
    assert (df["half_width"] >= df["mc_half_width"]).all() and df["probe_points"].gt(0).all()
    assert set(df.columns) >= {"bias_estimate", "quad_term", "covers", "covers_mc"}
    assert df.loc[(df["method"] == "uniform") & (df["param"] == 16), "quad_term"].gt(0).all()
    assert isinstance(df, pd.DataFrame)


def test_trials_carry_the_draws_std():
    rng = np.random.default_rng(3)
    values, costs = rng.normal(size=40), rng.integers(1, 9, size=40)
    tr = budgeted_trials(values, costs, 60, trial_generators(5, "std"))
    for t, g in enumerate(trial_generators(5, "std")):
        draws = g.integers(0, 40, size=61)
        m = int(tr.n_trajectories[t])
        assert tr.std[t] == pytest.approx(np.std(values[draws[:m]], ddof=1), rel=1e-12)


def test_auto_uses_few_points_on_constant_rewards_and_its_interval_holds():
    """Constant rewards: every candidate is exact and every return alike; auto takes the cheapest,
    and its interval, of width 0 from the Monte-Carlo part, still holds the value."""
    from mcquad.experiments.methods import get_method

    ts = TrajectorySet.from_list([np.full(2001, 3.0)] * 20)
    auto = get_method("auto")
    res = auto.trials(ts, 0.2, 5000, trial_generators(4, "const"), dt=1.0, gamma=1.0)
    assert res.mean_points < 10, res.choice
    ref = reference_table(ts, res.mean_points)
    pr = probe(res.levels, ref, trial_generators(4, "const", "probe"))
    iv = interval(res.trials.estimate, res.trials.std, res.trials.n_trajectories, probe=pr)
    assert iv.covers(q.full(np.full(2001, 3.0))).all()


def test_coverage_on_a_gymnasium_env_mcquad_does_not_ship():
    """Pendulum-v1 (Gymnasium's own, through the adapter) under a PD controller, 3 points per
    trajectory: the Student-t interval misses the fine-grid value in most trials, the total holds."""
    from mcquad.envs import env_class

    def pd_policy(obs):
        return np.clip(-(4.0 * np.arctan2(obs[..., 1], obs[..., 0]) + obs[..., 2]), -2, 2)[..., None]

    ts = TrajectorySet.from_list([np.asarray(r) for r in
                                  env_class("Pendulum-v1").rollout_batch(np.arange(60), pd_policy, horizon=200)])
    v = float(q.full_many(ts, dt=0.05).mean())
    vals, costs = q.uniform_many(ts, 100, dt=0.05)
    tr = budgeted_trials(vals, costs, 500, trial_generators(200, "pendulum"))
    ref = reference_table(ts, float(costs.mean()), dt=0.05)
    pr = probe([((1.0, vals, costs),)] * 200, ref, trial_generators(200, "pendulum", "probe"))
    assert interval(tr.estimate, tr.std, tr.n_trajectories, kind="mc").covers(v).mean() < 0.5
    assert interval(tr.estimate, tr.std, tr.n_trajectories, probe=pr).covers(v).mean() >= 0.9


def test_corrected_method_charges_its_probe_and_its_interval_is_the_corrected_one(tmp_path):
    """``corrected``: uniform h = 500 less the probe's bias, the probe inside the budget; unbiased
    (up to the reference's bias) where uniform is far off, with a narrower interval that holds."""
    from mcquad.experiments.methods import get_method

    ts = _curves()
    v = float(q.full_many(ts).mean())
    vals, costs = q.uniform_many(ts, 500)
    res = get_method("corrected").trials(ts, 500, 20000, trial_generators(100, "corr"), dt=1.0, gamma=1.0,
                                         base="uniform")
    tr, pr = res.trials, res.details["probe"]
    assert (tr.points_used <= 20000).all() and (pr.points >= 16 * 257).all()
    assert (tr.points_used - pr.points == tr.n_trajectories * 5).all()  # the rest on uniform, 5 points each
    np.testing.assert_array_equal(tr.estimate, res.details["uncorrected"] - pr.bias)
    assert abs(np.mean(tr.estimate) - v) < 3 * np.std(tr.estimate) / 10  # unbiased, over 100 trials
    assert abs(vals.mean() - v) > 20 * np.std(tr.estimate) / 10  # where uniform is not
    iv = interval(res.details["uncorrected"], tr.std, tr.n_trajectories, probe=pr, correct=True)
    np.testing.assert_array_equal(iv.value, tr.estimate)
    assert iv.covers(v).mean() >= 0.9
    with pytest.raises(InvalidArgument, match="unknown base method"):
        get_method("corrected").trials(ts, 500, 20000, trial_generators(1, "x"), dt=1.0, gamma=1.0,
                                       base="shared")


def test_estimate_command_prints_the_total_interval_by_default(tmp_path, capsys):
    """`mcquad estimate` at 5 points per trajectory: the total interval holds v in most trials, the
    Student-t one (``--interval mc``) in few."""
    from mcquad.cli import main

    _curves(S=40).save(tmp_path / "set")
    args = ["estimate", str(tmp_path / "set"), "--method", "uniform", "--param", "500", "--budget", "3000",
            "--trials", "40"]
    held = {}
    for kind in ("total", "mc"):
        assert main(args + ["--interval", kind]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith(f"interval ({kind})"))
        held[kind] = int(line.split("holds v")[1].split()[0])
    assert held["total"] >= 36 and held["mc"] <= 4
    assert main(args) == 0 and "interval (total)" in capsys.readouterr().out
