"""evaluate's two value conventions against a plain Gymnasium loop over the same seeds."""

import json

import gymnasium
import numpy as np
import pytest

from mcquad import quadrature as quad
from mcquad.evaluate import evaluate
from mcquad.testing.reference import plain_returns
from mcquad.values import returns_from_arrays

H = 41


def pd_policy(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


def loop_returns(seeds, gamma, env_id="Pendulum-v1", policy=pd_policy, **kw):
    """What a user writes: reset(seed), step until done, total += gamma**k * reward."""
    return plain_returns(gymnasium.make(env_id, **kw), lambda o: np.asarray(policy(o[None]))[0], seeds, gamma)[0]


def step_cost(obs, action, next_obs):
    """Pendulum's own reward, computed from the recorded step (a reward fn that matches the env's)."""
    th = np.arctan2(obs[:, 1].astype(np.float64), obs[:, 0])
    thdot = obs[:, 2].astype(np.float64)
    return -(((th + np.pi) % (2 * np.pi) - np.pi) ** 2 + 0.1 * thdot**2 + 0.001 * action[:, 0].astype(np.float64) ** 2)


# every step observed: the parameter that makes each method observe all H samples
EVERY_STEP = {
    "uniform": 1, "uniform-simpson": 1, "adaptive": 0.0, "adaptive-coarse": 0.0, "adaptive-simpson": 0.0,
    "global": H, "global-simpson": H, "causal": 0.0, "causal-simpson": 0.0, "neighbour": H,
    "learner1d": H, "shared": H,
}


@pytest.mark.parametrize("method", list(EVERY_STEP))
@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_every_step_observed_is_the_loops_return(method, gamma):
    res = evaluate("Pendulum-v1", pd_policy, budget=6 * H, method=method, param=EVERY_STEP[method],
                   gamma=gamma, seed=11, env_kwargs={"max_episode_steps": H})
    assert res.value_kind == "return" and res.n_trajectories == 6 and list(res.n_points) == [H] * 6
    want = loop_returns(res.seeds, gamma, max_episode_steps=H)
    np.testing.assert_allclose(res.estimates, want, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("method", ["uniform-simpson", "global", "adaptive"])
def test_a_reward_function_gives_the_loops_return_too(method):
    res = evaluate("Pendulum-v1", pd_policy, budget=4 * H, method=method, param=EVERY_STEP[method],
                   gamma=0.95, seed=2, reward=step_cost, horizon=H)
    want = loop_returns(res.seeds, 0.95, max_episode_steps=H)
    # the env computes its reward in float32 from float32 observations: agreement to float32
    np.testing.assert_allclose(res.estimates, want, rtol=1e-5)


def test_partial_observation_sums_the_linear_interpolant():
    # With the trapezoid rule, the return estimate is the sum at every step of the piecewise-linear
    # interpolant of the weighted rewards through the observed points.
    rng = np.random.default_rng(0)
    gamma = 0.97
    rs = [rng.normal(size=L) for L in (2, 7, 40, 41)]
    for h in (2, 3, 8):
        v, n = quad.uniform_many(rs, h, dt=1.0, gamma=gamma)
        got = returns_from_arrays(v, n, rs, gamma)
        for r, g in zip(rs, got):
            k = np.arange(len(r))
            piv = quad.uniform(r, h).pivots
            if len(piv) == len(r):
                continue
            wr = gamma**k * r
            assert g == pytest.approx(np.interp(k, piv, wr[piv]).sum(), rel=1e-12, abs=1e-12)


def test_integral_is_the_papers_value():
    res = evaluate("Pendulum-v1", pd_policy, budget=3 * H, method="uniform", param=1, gamma=0.9,
                   value="integral", seed=5, horizon=H)
    assert res.value_kind == "integral"
    rollouts = [np.array(loop_rewards(s)) for s in res.seeds]
    np.testing.assert_allclose(res.estimates, quad.full_many(rollouts, dt=0.05, gamma=0.9), rtol=1e-12)


def loop_rewards(seed):
    env = gymnasium.make("Pendulum-v1", max_episode_steps=H)
    obs, _ = env.reset(seed=int(seed))
    out, done = [], False
    while not done:
        obs, r, term, trunc, _ = env.step(pd_policy(obs[None])[0])
        out.append(float(r))
        done = term or trunc
    return out


def test_seed_none_draws_a_fresh_seed_that_reproduces():
    kw = dict(budget=200, method="global", param=9, horizon=H)
    a, b = evaluate("Pendulum-v1", pd_policy, **kw), evaluate("Pendulum-v1", pd_policy, **kw)
    assert a.seed != b.seed and a.seeds[0] == a.seed
    again = evaluate("Pendulum-v1", pd_policy, seed=a.seed, **kw)
    np.testing.assert_array_equal(again.estimates, a.estimates)


def test_cli_per_trajectory_json(capsys):
    from mcquad.cli import main

    argv = ["evaluate", "Pendulum-v1", "--policy", "tests.test_evaluate_value:pd_policy", "--method", "uniform",
            "--param", "1", "--env-kwarg", f"max_episode_steps={H}", "--budget", str(3 * H), "--gamma", "0.99",
            "--seed", "7", "--json", "--per-trajectory"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["seeds"] == [7, 8, 9] and d["points"] == [H] * 3 and d["value_kind"] == "return"
    np.testing.assert_allclose(d["estimates"], loop_returns([7, 8, 9], 0.99, max_episode_steps=H), rtol=1e-12)


def test_estimate_cli_reports_the_return(tmp_path, capsys):
    from mcquad.cli import main
    from mcquad.collect import collect

    ts = collect("Pendulum-v1", "tests.test_evaluate_value:pd_policy", 5, horizon=H, out=tmp_path / "d",
                 progress=False, engine="serial")
    want = np.mean([np.sum(0.9 ** np.arange(len(ts[j])) * ts[j]) for j in range(len(ts))])
    outs = {}
    for kind in ("return", "integral"):
        assert main(["estimate", str(tmp_path / "d"), "--method", "uniform", "--param", "1", "--budget",
                     "1000", "--trials", "3", "--gamma", "0.9", "--value", kind]) == 0
        out = capsys.readouterr().out
        outs[kind] = float(out.split("true value (fine grid)")[1].split()[0])
    assert outs["return"] == pytest.approx(want, rel=1e-5)
    assert outs["integral"] == pytest.approx(np.mean(quad.full_many(ts, dt=ts.dt, gamma=0.9)), rel=1e-5)
