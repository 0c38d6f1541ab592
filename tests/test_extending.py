"""The docs' "Extending mcquad" (docs/extending.md): each snippet runs as printed, and what it adds works end to end
(the rule in the samplers against the built-in trapezoid, the sampler against ``fixed`` and a lazy
source's count; both methods, each imported from a module of its own and nothing else changed, in a
sweep, in ``mcquad estimate`` and ``mcquad evaluate`` and their help; the env through
``check_batched_env`` and ``collect``)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import mcquad
from mcquad import quadrature as q
from mcquad.experiments.methods import METHODS
from mcquad.experiments.runner import run_sweep
from mcquad.experiments.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
SECTION = (ROOT / "docs" / "extending.md").read_text().split("\n## Development", 1)[0]


def _snippet(marker: str) -> dict:
    """Run the section's code block whose first line is ``# extending: <marker>``; its namespace."""
    (code,) = re.findall(rf"```python\n(# extending: {marker}\b.*?)```", SECTION, re.S)
    assert 10 <= len(code.strip().splitlines()) <= 40, marker
    ns = {"__name__": f"readme_{marker}"}
    exec(compile(code, f"docs/extending.md ({marker})", "exec"), ns)
    return ns


@pytest.fixture
def methods(tmp_path, monkeypatch):
    """Import the method snippets as modules of their own (``ext_sampler``, ``ext_method``), as a user's
    file would be; what they register is removed afterwards."""
    import importlib

    before = dict(METHODS)
    monkeypatch.syspath_prepend(str(tmp_path))
    mods = {}
    for marker in ("sampler", "method"):
        (code,) = re.findall(rf"```python\n(# extending: {marker}\b.*?)```", SECTION, re.S)
        (tmp_path / f"ext_{marker}.py").write_text(code)
        mods[marker] = importlib.import_module(f"ext_{marker}")
    yield mods
    for name in set(METHODS) - set(before):
        METHODS.pop(name)
    for marker in mods:
        sys.modules.pop(f"ext_{marker}", None)


def _signals():
    rng = np.random.default_rng(7)
    t = np.arange(700)
    return [np.array([1.5]), np.array([1.0, 3.0]), rng.normal(size=9),
            np.sin(t / 40.0) + 0.05 * rng.normal(size=700), np.where(t[:301] < 120, 0.0, 2.0),
            np.cumsum(rng.normal(size=97)).astype(np.float32)]


@pytest.fixture
def rule():
    yield _snippet("rule")
    q.RULES.pop("my_trapezoid", None)


def _lazy(ts):
    """A lazy source over the trajectories ts, reading each reward only when a sampler asks."""
    return q.CallbackSource([len(r) for r in ts], lambda traj, idx: [ts[m][i] for m, i in zip(traj, idx)])


def test_the_rule_equals_the_builtin_trapezoid_in_every_sampler(rule):
    assert "my_trapezoid" in q.RULES and q.get_rule("my_trapezoid").code is None  # the generic samplers
    calls = [lambda r, k: q.uniform(r, 7, rule=k, dt=0.5, gamma=0.9),
             lambda r, k: q.adaptive(r, 1e-2, rule=k, dt=0.5, gamma=0.9),
             lambda r, k: q.adaptive(r, 0.0, rule=k),
             lambda r, k: q.global_adaptive(r, tol=1e-3, max_points=40, rule=k),
             lambda r, k: q.causal(r, 1e-2, rule=k), lambda r, k: q.fixed(r, [3, 4, 50, 51, 200], rule=k),
             lambda r, k: q.neighbour(r, max_points=17, rule=k, dt=0.5, gamma=0.9)]
    for r in _signals():
        for call in calls:
            mine, builtin = call(r, "my_trapezoid"), call(r, "trapezoid")
            assert np.array_equal(mine.pivots, builtin.pivots) and mine.n_points == builtin.n_points
            assert mine.value == pytest.approx(builtin.value, rel=1e-12, abs=1e-12)
    ts = _signals()
    for many in (lambda k: q.adaptive_many(ts, 1e-2, rule=k),
                 lambda k: q.global_adaptive_many(ts, max_points=9, rule=k),
                 lambda k: q.neighbour_many(ts, max_points=9, rule=k),
                 lambda k: q.neighbour_many(_lazy(ts), max_points=9, rule=k)):
        (v1, n1), (v2, n2) = many("my_trapezoid"), many("trapezoid")
        assert np.array_equal(n1, n2) and np.allclose(v1, v2, rtol=1e-12, atol=1e-12)


def test_the_sampler_is_the_trapezoid_over_its_points_and_charges_what_it_reads(methods):
    sampler = methods["sampler"].geometric_many
    rng = np.random.default_rng(3)
    ts = [rng.normal(size=L) for L in (1, 2, 50, 1000, 1000)]
    values, n_points = sampler(ts, 20, dt=0.1, gamma=0.95)
    assert values.dtype == np.float64 and n_points.dtype == np.int64 and n_points.tolist()[:2] == [1, 2]
    for r, v, n in zip(ts[2:], values[2:], n_points[2:]):  # against fixed() over the same indices
        idx = np.unique(np.geomspace(1, len(r), 20).round().astype(np.int64) - 1)
        ref = q.fixed(r, idx, dt=0.1, gamma=0.95)
        assert n == ref.n_points == len(idx) and v == pytest.approx(ref.value, rel=1e-12)
    src = q.CallbackSource([len(r) for r in ts], lambda t, i: np.array([ts[a][b] for a, b in zip(t, i)]))
    lazy_values, lazy_points = sampler(src, 20, dt=0.1, gamma=0.95)
    assert np.array_equal(lazy_values, values) and np.array_equal(lazy_points, n_points)
    assert src.n_evaluations == n_points.sum()  # it reads exactly what it charges


def test_the_methods_run_in_a_sweep_in_estimate_and_in_evaluate(methods, tmp_path, capsys):
    from mcquad.cli import build_parser, main
    from mcquad.collect import collect

    assert {"geometric", "split"} <= set(METHODS)  # importing each module registered its method
    env = dict(id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=6, budget_base=300,
               env_kwargs={"refine": 2})
    spec = parse_spec({"name": "ext", "trials": 4, "env": [env], "budget_multipliers": [1, 4],
                       "method": [{"name": "geometric", "values": [8, 32]},
                                  {"name": "split", "values": [2, 8]}]})
    df = run_sweep(spec, tmp_path / "out", engine="serial", progress=False)
    assert set(df["method"]) == {"geometric", "split"} and len(df) == 2 * 2 * 2 * 4
    assert (df["points_used"] <= df["budget"]).all() and (df["points_used"] > 0).all()
    assert np.isfinite(df["estimate"]).all()
    err = (df["estimate"] - df["true_value"]).abs() / df["true_value"].abs()
    assert err.max() < 0.05  # CartPole's drop policy: a nearly constant reward

    for command in ("estimate", "evaluate"):  # each command's --help lists both
        with pytest.raises(SystemExit):
            build_parser().parse_args([command, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        assert "geometric" in out and "split" in out and "n for geometric" in out, command
    collect("mcquad/CartPole-v0", "cartpole/drop", 6, env_kwargs={"refine": 2}, out=tmp_path / "set",
            progress=False)
    for name, param in (("geometric", "16"), ("split", "4")):
        assert main(["estimate", str(tmp_path / "set"), "--method", name, "--param", param, "--budget", "400",
                     "--trials", "5", "--value", "integral", "--quiet"]) == 0
        out = capsys.readouterr().out
        assert "infeasible trials       0 of 5" in out and "mean |error|" in out, name
    assert main(["evaluate", "mcquad/CartPole-v0", "--env-kwarg", "refine=2", "--policy", "cartpole/drop",
                 "--method", "geometric", "--param", "16", "--budget", "400", "--seed", "1", "--json",
                 "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "geometric" and d["points_used"] <= 400 and d["n_trajectories"] >= 400 // 16
    res = mcquad.evaluate("mcquad/CartPole-v0", "cartpole/drop", env_kwargs={"refine": 2}, budget=400, seed=1,
                          method="geometric", param=16, value="integral")
    ts = collect("mcquad/CartPole-v0", "cartpole/drop", res.n_trajectories, env_kwargs={"refine": 2}, seed0=1,
                 progress=False)
    want, n = methods["sampler"].geometric_many(ts, 16, dt=ts.dt)  # the sampler on the same trajectories
    assert np.array_equal(res.estimates, want) and res.points_used == n.sum()


def test_the_env_passes_the_checker_and_collects_its_own_rewards():
    import gymnasium

    import mcquad
    from mcquad.collect import collect
    from mcquad.envs import check_batched_env, probe_policy

    try:
        decay = _snippet("env")["Decay"]  # registers my/Decay-v0 and runs check_batched_env
        policy = probe_policy(decay())
        check_batched_env(decay, policy, seeds=[0, 5, 9], horizon=None)  # its own horizon too
        ts = collect("my/Decay-v0", policy, 5, seed0=3, progress=False)
        mine = decay.rollout_batch(np.arange(3, 8), policy)
        assert ts.lengths.tolist() == [500] * 5 and ts.dt == 0.01  # through Gymnasium: the Env's dt
        assert all(np.array_equal(a, b) for a, b in zip(ts, mine))
        res = mcquad.evaluate("my/Decay-v0", policy, budget=2000, seed=0, value="integral")  # budgeted
        v = q.full_many(collect("my/Decay-v0", policy, 300, seed0=10_000, progress=False), dt=0.01).mean()
        assert res.points_used <= 2000 and abs(res.value - v) < 2 * (res.ci_high - res.ci_low)
        # u = 0: x_k = x_0 (1 - dt)^k, so r_k = -x_0^2 (1 - dt)^(2k + 2)
        (r,) = decay.rollout_batch([4], lambda obs, t: np.zeros((len(obs), 1)), horizon=50)
        x0 = decay().reset(seed=4)[0][0]
        assert np.allclose(r, -x0 * x0 * 0.99 ** (2 * np.arange(50) + 2), rtol=1e-12, atol=0)
    finally:
        gymnasium.registry.pop("my/Decay-v0", None)
