"""Sweep methods: the registry, global, causal, shared schedule, mlmc, auto; reward-noise sets."""

import numpy as np
import pandas as pd
import pytest

from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.estimator import trial_generators
from mcquad.experiments.methods import METHODS, get_method
from mcquad.experiments.methods.mlmc import mlmc_trials
from mcquad.experiments.methods.shared import schedule_from_pilots, shared_trials
from mcquad.experiments.runner import _job, env_data, true_value
from mcquad.experiments.spec import EnvSpec
from mcquad.trajectories import TrajectorySet


@pytest.fixture(scope="module")
def ts():
    """30 smooth trajectories of different lengths with a sharp fall at the end (like CartPole's)."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(30):
        L = int(rng.integers(400, 460))
        t = np.arange(L)
        out.append(1 + 0.1 * np.sin(t / 60 + rng.uniform(0, 3)) - np.sqrt(np.maximum(0, t - (L - 40)) / 40))
    return TrajectorySet.from_list(out)


def test_per_start_methods_are_the_quadrature_functions(ts):
    v, n = get_method("global").per_start(ts, 17, dt=1.0, gamma=0.99, rule="simpson")
    ev, en = q.global_adaptive_many(ts, max_points=17, dt=1.0, gamma=0.99, rule="simpson")
    assert np.array_equal(v, ev) and np.array_equal(n, en) and n.max() <= 17
    v, n = get_method("causal").per_start(ts, 0.01, dt=0.5, gamma=1.0)
    ev, en = q.causal_many(ts, 0.01, dt=0.5)
    assert np.array_equal(v, ev) and np.array_equal(n, en)


def test_schedule_from_pilots():
    s = schedule_from_pilots([np.array([0, 5, 6, 7, 100]), np.array([0, 6, 50, 90])], 4)
    assert list(s) == sorted(set(s)) and len(s) <= 4 and s[0] == 0 and s[-1] == 100
    assert list(schedule_from_pilots([np.array([0, 3, 9])], 10)) == [0, 3, 9]


@pytest.mark.parametrize("budget", [40, 200, 1000, 5000])
@pytest.mark.parametrize("name, value", [("shared", 9), ("shared", 33), ("mlmc", 3), ("mlmc", 9),
                                         ("auto", 0.2), ("auto", 0.5)])
def test_budget_never_exceeded(ts, name, value, budget):
    gens = trial_generators(6, 1, name, budget)
    tr = get_method(name).trials(ts, value, budget, gens, dt=1.0, gamma=1.0).trials
    assert np.all(tr.points_used <= budget)
    assert np.all(tr.feasible == np.isfinite(tr.estimate))
    assert np.all(tr.points_used[tr.feasible] > 0)


def test_shared_charges_its_pilot(ts):
    n, pilot = 9, 4
    gens = trial_generators(5, 2)
    # each pilot trajectory costs 2n points (global adaptive within 2n), so 4 pilots cost 72
    pilot_cost = pilot * 2 * n
    res = shared_trials(ts, n, pilot_cost, gens, dt=1.0, gamma=1.0, pilot=pilot)
    tr = res.trials
    assert res.details["pilot_points"] == pilot_cost
    assert np.all(tr.n_trajectories == pilot) and np.all(tr.points_used == pilot_cost)  # nothing left
    tr = shared_trials(ts, n, pilot_cost - 1, trial_generators(5, 2), dt=1.0, gamma=1.0, pilot=pilot).trials
    assert not tr.feasible.any() and np.all(tr.points_used == 0)  # the pilot alone does not fit
    res = shared_trials(ts, n, 1000, trial_generators(5, 2), dt=1.0, gamma=1.0, pilot=pilot)
    tr = res.trials
    later = (tr.points_used - pilot_cost) / (tr.n_trajectories - pilot)
    assert np.all(later <= n + 1) and 1000 - tr.points_used.max() < n + 2  # the rest is spent
    assert res.details["schedule_points"] <= n + 1
    assert res.mean_points == pytest.approx(np.mean(tr.points_used / tr.n_trajectories))  # pilot included


def test_mlmc_has_the_fine_levels_bias(ts):
    # fine level = every sample (max_points >= L), so mlmc is unbiased for the true value,
    # while its coarse level alone (3 points) is far off
    v = q.full_many(ts).mean()
    T = 300
    res = mlmc_trials(ts, 3, 3000, trial_generators(T, 4), dt=1.0, gamma=1.0, fine_points=1000,
                      fine_fraction=0.4)
    tr = res.trials
    assert tr.feasible.all() and np.all(tr.points_used <= 3000)
    se = tr.estimate.std(ddof=1) / np.sqrt(T)
    assert abs(tr.estimate.mean() - v) < 4 * se
    coarse, _ = q.global_adaptive_many(ts, max_points=3)
    assert abs(coarse.mean() - v) > 20 * se
    assert res.details["coarse_points"] == 3 and res.mean_points > 3  # fine trajectories cost more


def test_shared_rejects_bad_options(ts):
    with pytest.raises(InvalidArgument, match="shared"):
        shared_trials(ts, 1, 100, trial_generators(1, 0), dt=1.0, gamma=1.0)


def test_auto_reports_its_choice_and_beats_a_poor_fixed_choice(ts):
    res = get_method("auto").trials(ts, 0.2, 3000, trial_generators(8, 3), dt=1.0, gamma=1.0)
    tr = res.trials
    assert len(res.choice) == 8 and all(isinstance(c, str) and c for c in res.choice)
    v = q.full_many(ts).mean()
    auto_err = np.abs(tr.estimate - v).mean()
    # uniform h = 200 on these trajectories misses the fall at the end: a large bias
    vals, costs = q.uniform_many(ts, 200)
    assert auto_err < abs(vals.mean() - v) / 3


def _item(tmp_path, data, truth, tag):
    return dict(env="E", env_id="x", data=str(data), method="auto", method_name="auto", options={},
                value=0.2, gamma=1.0, budgets=[500, 3000], multipliers=[1, 6], trials=5, seed=0,
                true_value=truth, part=str(tmp_path / f"{tag}.parquet"))


def test_auto_never_reads_the_true_value(ts, tmp_path):
    ts.save(tmp_path / "set")
    right = pd.read_parquet(_job(_item(tmp_path, tmp_path / "set", float(q.full_many(ts).mean()), "a")))
    wrong = pd.read_parquet(_job(_item(tmp_path, tmp_path / "set", -123.0, "b")))
    for col in ("estimate", "choice", "n_trajectories", "points_used", "mean_points"):
        assert right[col].tolist() == wrong[col].tolist()
    assert not np.allclose(right["abs_error"], wrong["abs_error"])
    assert right["choice"].str.len().min() > 0


def _pilot_rows(ts, points, noise=0.0, seed=0):
    """``choose``'s rows on surrogates of every trajectory of ``ts``, its pilot global adaptive within ``points``."""
    from mcquad.experiments.methods.auto import _surrogates, choose
    from mcquad.experiments.methods.per_start import GLOBAL, UNIFORM
    from mcquad.experiments.methods.registry import per_start_methods

    res = [q.global_adaptive(ts[i], max_points=points) for i in range(len(ts))]
    vals, pivs = [r.value for r in res], [r.pivots for r in res]
    sur, clean = _surrogates(ts, range(len(ts)), pivs, noise, np.random.default_rng(seed))
    return choose(sur, points, 5000, float(np.var(vals, ddof=1)), dt=1.0, gamma=1.0, methods=per_start_methods(),
                  uniform=UNIFORM, global_=GLOBAL, clean=clean).rows


def test_auto_does_not_judge_the_pilots_method_on_the_pilots_own_knots(ts):
    # On the surrogates, global adaptive (trapezoid) retraces the pilot: at the pilot's size it reads
    # exactly the knots and looks exact.  It is a candidate only up to half the pilot's points.
    rows = _pilot_rows(ts, 65)
    own = [r.param for r in rows if r.candidate.method.name == "global" and not r.candidate.options]
    simpson = [r.param for r in rows if r.candidate.method.name == "global" and r.candidate.options]
    assert own and max(own) <= 32 and max(simpson) > 65


def test_auto_has_no_tolerance_driven_candidates(ts):
    # a stopping threshold on unseen trajectories' data is what a pilot cannot judge
    assert {r.candidate.method.name for r in _pilot_rows(ts, 33)} == {"uniform", "global", "mlmc"}


def test_auto_counts_observation_noise_as_error(ts):
    # Reading every sample of a noisy surrogate is exact for its noisy sum but off the clean
    # value by the noise: error variance noise² (L - 1.5) per trajectory (trapezoid weights).
    s = 0.3
    row = next(r for r in _pilot_rows(ts, 33, noise=s) if r.candidate.method.name == "uniform" and r.param == 1
               and not r.candidate.options)
    expected = s * s * (np.mean(ts.lengths) - 1.5)
    assert 0.6 * expected < row.error_var < 1.5 * expected


def test_auto_rejects_bad_fraction(ts):
    with pytest.raises(InvalidArgument, match="pilot_fraction"):
        get_method("auto").trials(ts, 1.5, 100, trial_generators(1, 0), dt=1.0, gamma=1.0)


def test_reward_noise_set(tmp_path):
    env = EnvSpec(id="mcquad/LinearQuadratic-v0", label="LQ", policy="linear/zero", n_starts=20,
                  budget_base=100, env_kwargs={"T": 0.5, "dt": 0.01}, reward_noise=0.3)
    path = env_data(env, tmp_path, progress=False)
    noisy = TrajectorySet.load(path)
    clean = TrajectorySet.load(noisy.meta["reward_noise"]["source"])
    assert noisy.meta["reward_noise"]["std"] == 0.3 and noisy.dt == clean.dt
    d = np.asarray(noisy.rewards) - np.asarray(clean.rewards)
    assert abs(d.std() - 0.3) < 0.03 and abs(d.mean()) < 0.03
    assert env_data(env, tmp_path, progress=False) == path  # reused, same noise
    assert np.array_equal(TrajectorySet.load(path).rewards, noisy.rewards)
    # the value is the noise-free one
    assert true_value(env, noisy, 1.0) == float(np.mean(q.full_many(clean, dt=clean.dt)))


def test_registry_declares_kinds_and_properties():
    kinds = {name: m.kind for name, m in METHODS.items()}
    assert kinds == {"uniform": "per_start", "adaptive": "per_start", "global": "per_start",
                     "causal": "per_start", "neighbour": "per_start", "learner1d": "per_start",
                     "shared": "budgeted", "mlmc": "budgeted", "auto": "budgeted", "corrected": "budgeted"}
    assert [n for n, m in METHODS.items() if m.paper] == ["uniform", "adaptive"]
    assert [n for n, m in METHODS.items() if m.peer] == ["learner1d"]
    assert [n for n, m in METHODS.items() if m.tuned] == ["auto"]
    assert not METHODS["uniform"].adaptive and METHODS["adaptive"].adaptive
    with pytest.raises(InvalidArgument, match="unknown method 'trapz'"):
        get_method("trapz")


def test_auto_draws_its_candidates_from_the_methods_it_is_given(ts):
    from mcquad.experiments.methods.auto import auto_trials
    from mcquad.experiments.methods.base import Method
    from mcquad.experiments.schema import integer

    calls = []

    def every_kth(trajectories, k, *, dt, gamma):  # a new per-start method: uniform under another name
        calls.append(k)
        return q.uniform_many(trajectories, int(k), dt=dt, gamma=gamma)

    new = Method("every-kth", "k", integer(min=1), per_start=every_kth,
                 auto_grid=lambda L, s: [({}, [8, 32])])
    res = auto_trials(ts, 0.2, 3000, trial_generators(4, 3), dt=1.0, gamma=1.0, methods=[new])
    assert set(calls) >= {8, 32}
    picked = {c.split()[0] for c in res.choice}
    assert picked <= {"every-kth", "mlmc", "uniform"}  # uniform: Zhang et al.'s step h*, mlmc: two levels
    assert not any(c.startswith(("adaptive", "global")) for c in res.choice)


def test_a_registered_method_runs_in_a_sweep(tmp_path, monkeypatch):
    """What adding a method takes: a Method, and its entry in the registry."""
    from mcquad.experiments.methods.base import Method
    from mcquad.experiments.runner import run_sweep
    from mcquad.experiments.schema import integer
    from mcquad.experiments.spec import parse_spec

    def every_kth(trajectories, k, *, dt, gamma):
        return q.uniform_many(trajectories, int(k), dt=dt, gamma=gamma)

    monkeypatch.setitem(METHODS, "every-kth", Method("every-kth", "k", integer(min=1), per_start=every_kth))
    env = dict(id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=4, budget_base=200,
               env_kwargs={"refine": 2})
    spec = parse_spec({"name": "ext", "trials": 3, "env": [env],
                       "method": [{"name": "every-kth", "values": [4]}, {"name": "uniform", "values": [4]}]})
    with pytest.raises(InvalidArgument, match="unknown key 'method\\[0\\].rule'"):  # it declared no options
        parse_spec({"env": [env], "method": [{"name": "every-kth", "values": [4], "rule": "simpson"}]})
    df = run_sweep(spec, tmp_path / "out", engine="serial", progress=False)
    new, old = (df[df["method"] == m].reset_index(drop=True) for m in ("every-kth", "uniform"))
    assert (new["param_name"] == "k").all()
    assert len(new) == len(old) == 3 and (new["points_used"] <= new["budget"]).all()
    for col in ("mean_points", "h_hat"):  # per-start: the same table as uniform's (the draws differ by label)
        assert new[col].tolist() == old[col].tolist()


def test_an_alias_is_a_name_and_one_option_read_in_one_place():
    from mcquad.experiments.methods import resolve
    from mcquad.experiments.spec import parse_spec

    assert resolve("adaptive-coarse") == (METHODS["adaptive"], {"accept": "coarse"})
    assert resolve("uniform-simpson", {}) == (METHODS["uniform"], {"rule": "simpson"})
    assert resolve("corrected-global") == (METHODS["corrected"], {"base": "global"})
    assert resolve("global", {"rule": "simpson", "tol": 0}) == (METHODS["global"], {"rule": "simpson", "tol": 0})
    for name, options, match in (("adaptive-sideways", None, "unknown method 'adaptive-sideways'"),
                                 ("adaptive-coarse", {"accept": "fine"}, "sets accept='coarse'"),
                                 ("causal", {"accept": "coarse"}, "option 'accept' does not apply to method "
                                                                  "'causal' .it takes rule, min_step"),
                                 ("uniform", {"rule": "trapz"}, "must be one of 'trapezoid'")):
        with pytest.raises(InvalidArgument, match=match):
            resolve(name, options)
    env = dict(id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=4, budget_base=200)
    spec = parse_spec({"env": [env], "method": [{"name": "adaptive-coarse", "values": [0.1]},
                                                {"name": "adaptive", "accept": "coarse", "values": [0.1],
                                                 "label": "written-out"}]})
    (a, b) = spec.methods
    assert (a.name, a.options, a.label) == ("adaptive", {"accept": "coarse"}, "adaptive-coarse")
    assert (b.name, b.options) == (a.name, a.options)
    with pytest.raises(InvalidArgument, match="sets accept = 'coarse'"):
        parse_spec({"env": [env], "method": [{"name": "adaptive-coarse", "accept": "fine", "values": [0.1]}]})
