"""evaluate's default interval holds the quadrature error: a bias probe charged to the budget."""

import numpy as np
import pytest

import mcquad
from mcquad import quadrature as quad
from mcquad.collect import collect
from mcquad.errors import InvalidArgument
from mcquad.estimator import PROBES

KW = {"refine": 2, "reward": "smooth"}  # smooth CartPole, ~108 samples per trajectory, cartpole/drop


@pytest.fixture(scope="module")
def truth():
    """The full-grid value on 4,000 starts disjoint from the evaluations' (standard error 0.011)."""
    ts = collect("mcquad/CartPole-v0", "cartpole/drop", 4000, env_kwargs=KW, progress=False, engine="serial",
                 seed0=10**6)
    return float(quad.full_many(ts, dt=ts.dt).mean())


@pytest.mark.parametrize("method, param", [("global", 5), ("uniform", 64), ("global", 9)])
def test_total_interval_holds_a_bias_the_student_t_one_excludes(truth, method, param):
    # at B = 20,000 each method's bias (-11, -19, -1.4) is many Monte-Carlo half-widths (0.02-0.06)
    kw = dict(budget=20_000, method=method, param=param, env_kwargs=KW, value="integral", seed=0)
    total = mcquad.evaluate("mcquad/CartPole-v0", "cartpole/drop", **kw)
    mc = mcquad.evaluate("mcquad/CartPole-v0", "cartpole/drop", interval="mc", **kw)
    assert (total.interval, mc.interval) == ("total", "mc")
    assert total.ci_low <= truth <= total.ci_high
    assert not mc.ci_low <= truth <= mc.ci_high
    assert total.bias_estimate < 0 and total.quad_term > 10 * total.mc_half_width
    # the probe's trajectories are the first ones, taken by the budget rule as any others:
    # the same trajectories as the Monte-Carlo run's, fewer of them
    M = total.n_trajectories
    assert list(total.seeds) == list(range(M)) and M < mc.n_trajectories
    np.testing.assert_array_equal(total.estimates, mc.estimates[:M])
    assert total.points_used == total.n_points.sum() + total.probe_points <= 20_000


class Counting:
    def __init__(self):
        self.evaluations = 0

    def __call__(self, obs, action, next_obs):
        self.evaluations += len(obs)
        th = np.arctan2(obs[:, 1].astype(np.float64), obs[:, 0])
        return -(th**2 + 0.1 * next_obs[:, 2].astype(np.float64) ** 2)


def pd_policy(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


@pytest.mark.parametrize("method, param", [("uniform", 16), ("adaptive", 0.5), ("auto", None), ("shared", 5)])
def test_a_reward_function_is_called_exactly_for_the_points_charged_probe_included(method, param):
    fn = Counting()
    res = mcquad.evaluate("Pendulum-v1", pd_policy, budget=4000, method=method, param=param, reward=fn, seed=1,
                          env_kwargs={"max_episode_steps": 50})
    assert res.interval == "total" and res.probe_points > 0
    assert fn.evaluations == res.points_used <= 4000
    assert np.isfinite(res.bias_estimate) and res.bias_se >= 0 and res.ci_low <= res.value <= res.ci_high


def test_constant_rewards_get_a_zero_width_interval_that_holds_the_value():
    res = mcquad.evaluate("Pendulum-v1", pd_policy, budget=4000, method="global", param=3,
                          reward=lambda o, a, n: np.full(len(o), -1.0), seed=0, env_kwargs={"max_episode_steps": 50})
    assert res.interval == "total" and res.value == res.ci_low == res.ci_high == -50.0


def test_a_budget_that_cannot_afford_the_probe_says_so_and_gives_the_monte_carlo_interval():
    res = mcquad.evaluate("Pendulum-v1", pd_policy, budget=2000, method="global", param=5, seed=0,
                          env_kwargs={"max_episode_steps": 100})
    assert res.interval == "mc" and "cannot afford the bias probe" in res.interval_note
    assert res.quad_term == 0.0 and res.probe_points == 0
    assert f"{PROBES} trajectories" in res.interval_note


def test_interval_must_be_total_or_mc():
    with pytest.raises(InvalidArgument, match="interval"):
        mcquad.evaluate("Pendulum-v1", pd_policy, budget=100, method="uniform", param=4, interval="t")


def test_cli_prints_the_probe_and_the_json_carries_the_parts(tmp_path, capsys):
    import json

    from mcquad.cli import main

    (tmp_path / "pd.py").write_text("import numpy as np\n"
                                    "def policy(obs, t=None):\n"
                                    "    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)\n")
    argv = ["evaluate", "Pendulum-v1", "--policy", f"{tmp_path}/pd.py:policy", "--budget", "6000", "--method",
            "global", "--param", "5", "--seed", "0", "--env-kwarg", "max_episode_steps=50", "--quiet", "--json"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["interval"] == "total" and d["probe_points"] > 0 and d["quad_term"] > 0
    assert "Monte-Carlo and quadrature error" in err and "bias probe:" in err
    assert main(argv + ["--interval", "mc"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["interval"] == "mc" and d["probe_points"] == 0
