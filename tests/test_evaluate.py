"""mcquad.evaluate: any env, any policy, rewards computed only where observed, exact budget accounting."""

import gymnasium
import numpy as np
import pytest
from scipy import stats

import mcquad
from mcquad import quadrature as quad
from mcquad.collect import collect
from mcquad.envs import env_class
from mcquad.errors import InvalidArgument
from mcquad.evaluate import evaluate
from mcquad.experiments.methods import METHODS, resolve

H = 41  # short Pendulum episodes keep these tests fast
PARAMS = {
    "uniform": 4,
    "uniform-simpson": 4,
    "adaptive": 0.01,
    "adaptive-coarse": 0.01,
    "adaptive-simpson": 0.001,
    "global": 9,
    "global-simpson": 9,
    "causal": 0.001,
    "causal-simpson": 0.001,
    "neighbour": 9,
    "learner1d": 9,
    "shared": 9,
    "auto": 0.2,
}  # every method evaluate runs, by a name or an alias


def pd_policy(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


def cost(obs, action, next_obs):
    """A reward of the step, in float64 (a stand-in for an expensive reward model)."""
    th = np.arctan2(obs[:, 1].astype(np.float64), obs[:, 0])
    return -(th**2 + 0.1 * next_obs[:, 2].astype(np.float64) ** 2 + 0.001 * action[:, 0] ** 2)


class Counting:
    def __init__(self, fn=cost):
        self.fn, self.evaluations, self.calls = fn, 0, 0

    def __call__(self, obs, action, next_obs):
        assert len(obs) == len(action) == len(next_obs) > 0
        self.evaluations += len(obs)
        self.calls += 1
        return self.fn(obs, action, next_obs)


def reference(method, budget, episodes_rewards, dt):
    """The budget rule on arrays: the longest prefix of trajectories whose costs fit."""
    m, opts = resolve(method)
    values, counts = m.per_start(episodes_rewards, PARAMS[method], dt=dt, gamma=1.0, **opts)
    m = int(np.searchsorted(np.cumsum(counts), budget, side="right"))
    return values[:m], counts[:m]


def test_env_rewards_path_is_the_samplers_on_the_rollouts():
    res = evaluate("Pendulum-v1", pd_policy, budget=500, method="uniform", param=4, horizon=H, seed=3,
                   value="integral")
    M = 500 // 11  # Uniform(4) on 41 samples observes 11
    rollouts = env_class("Pendulum-v1").rollout_batch(np.arange(3, 3 + M), pd_policy, horizon=H)
    want, _ = quad.uniform_many(rollouts, 4, dt=0.05)
    np.testing.assert_array_equal(res.estimates, want)
    assert (res.n_trajectories, res.points_used, res.points_dropped) == (M, 11 * M, 0)
    assert list(res.seeds) == list(range(3, 3 + M)) and res.dt == 0.05
    assert res.value == want.mean() and res.points_per_trajectory == 11.0
    lo, hi = stats.t.interval(0.95, M - 1, loc=want.mean(), scale=stats.sem(want))
    assert res.ci_low == pytest.approx(lo, rel=1e-12) and res.ci_high == pytest.approx(hi, rel=1e-12)


def test_mcquad_env_uses_its_fast_simulator():
    kw = {"refine": 2, "reward": "smooth"}
    res = evaluate("mcquad/CartPole-v0", "cartpole/drop", budget=300, method="global", param=9, env_kwargs=kw,
                   value="integral", seed=0)
    ts = collect(
        "mcquad/CartPole-v0",
        "cartpole/drop",
        res.n_trajectories,
        env_kwargs=kw,
        progress=False,
        engine="serial",
    )
    want, _ = quad.global_adaptive_many(ts, max_points=9, dt=ts.dt)
    np.testing.assert_array_equal(res.estimates, want)


@pytest.mark.parametrize("method", [m for m in PARAMS if m not in ("shared", "auto")])
def test_lazy_reward_equals_the_array_path_and_counts_exactly(method):
    budget = 300
    fn = Counting()
    res = evaluate(
        "Pendulum-v1", pd_policy, budget=budget, method=method, param=PARAMS[method], reward=fn, horizon=H,
        value="integral", seed=0,
    )
    eps = env_class("Pendulum-v1").rollout_record(np.arange(res.n_trajectories + 1), pd_policy, horizon=H)
    arrays = [cost(e.obs, e.actions, e.next_obs) for e in eps]
    want, counts = reference(method, budget, arrays, 0.05)
    np.testing.assert_array_equal(res.estimates, want)
    np.testing.assert_array_equal(res.n_points, counts)
    assert fn.evaluations == res.points_used <= budget
    assert res.points_used == counts.sum() + res.points_dropped
    assert fn.calls < fn.evaluations  # requests are batched (across trajectories, and within one)


@pytest.mark.parametrize("method", list(PARAMS))
def test_evaluations_equal_points_charged_within_budget(method):
    for budget in (57, 400):
        fn = Counting()
        res = evaluate(
            "Pendulum-v1", pd_policy, budget=budget, method=method, param=PARAMS[method], reward=fn, horizon=H,
            seed=0,
        )
        assert fn.evaluations == res.points_used <= budget, (method, budget)
        if res.n_trajectories:
            assert res.points_used >= res.n_points.sum()
        assert (
            evaluate(
                "Pendulum-v1", pd_policy, budget=budget, method=method, param=PARAMS[method], horizon=H, seed=0
            ).points_used
            <= budget
        )


def test_a_trajectory_that_does_not_fit():
    # adaptive's cost is known only by running it: the misfit is attempted, its evaluations charged.
    fn = Counting()
    # A tiny tol splits every interval, one level of the bisection per request: the third trajectory
    # gets some levels in before a request would pass the cap.
    res = evaluate("Pendulum-v1", pd_policy, budget=100, method="adaptive", param=1e-12, reward=fn, horizon=H, seed=0)
    assert res.n_trajectories == 2 and list(res.n_points) == [H, H]
    assert 0 < res.points_dropped == fn.evaluations - 2 * H <= 100 - 2 * H
    # uniform's cost depends on the length only: it stops before the misfit, observing nothing of it.
    fn = Counting()
    res = evaluate("Pendulum-v1", pd_policy, budget=100, method="uniform", param=1, reward=fn, horizon=H, seed=0)
    assert res.n_trajectories == 2 and res.points_dropped == 0 and fn.evaluations == 2 * H
    # the env's own rewards come with the simulation: the misfit costs nothing either way.
    res = evaluate("Pendulum-v1", pd_policy, budget=100, method="adaptive", param=1e-12, horizon=H, seed=0)
    assert (res.n_trajectories, res.points_used, res.points_dropped) == (2, 2 * H, 0)


class RewardFromObs(gymnasium.Wrapper):
    """Pendulum whose reward is ``cost`` of the step, so the env's reward and a reward fn agree."""

    def reset(self, **kw):
        self._obs, info = self.env.reset(**kw)
        return self._obs, info

    def step(self, action):
        obs, _, term, trunc, info = self.env.step(action)
        r = float(cost(self._obs[None], np.asarray(action, np.float32).reshape(1, -1), obs[None])[0])
        self._obs = obs
        return obs, r, term, trunc, info


@pytest.mark.parametrize("method", ["adaptive", "global-simpson", "shared", "auto"])
def test_env_reward_and_reward_fn_give_the_same_estimate(method):
    def make():
        return RewardFromObs(gymnasium.make("Pendulum-v1", max_episode_steps=H))

    a = evaluate(make, pd_policy, budget=600, method=method, param=PARAMS[method], seed=0)
    b = evaluate(make, pd_policy, budget=600, method=method, param=PARAMS[method], reward=cost, seed=0)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    assert (a.method, a.param, a.n_trajectories) == (b.method, b.param, b.n_trajectories)
    assert a.points_used == b.points_used - b.points_dropped


def test_auto_reports_its_choice_and_the_probes_bias():
    res = evaluate("Pendulum-v1", pd_policy, budget=4000, horizon=H, seed=0)
    assert res.requested == "auto" and METHODS[res.method].kind == "per_start"
    assert resolve(res.method, res.options) == (METHODS[res.method], res.options)
    assert np.isfinite(res.param) and np.isfinite(res.bias_estimate) and res.bias_se >= 0
    assert res.interval == "total" and res.points_used <= 4000 and res.n_trajectories > 8


def test_single_observation_policy_and_factory_env():
    def single(obs, t=None):
        return np.clip([-8.0 * obs[1] - 2.0 * obs[2]], -2.0, 2.0)

    a = evaluate("Pendulum-v1", single, budget=200, method="uniform", param=8, horizon=H, seed=0)
    b = evaluate(
        lambda: gymnasium.make("Pendulum-v1", max_episode_steps=H),
        pd_policy,
        budget=200,
        method="uniform",
        param=8,
        seed=0,
    )
    np.testing.assert_allclose(a.estimates, b.estimates, rtol=1e-6)


def test_to_dict_is_json_ready():
    import json

    res = evaluate("Pendulum-v1", pd_policy, budget=100, method="uniform", param=8, horizon=H, seed=0)
    d = json.loads(json.dumps(res.to_dict()))
    assert {"value", "ci_low", "ci_high", "n_trajectories", "points_used", "method", "param"} <= set(d)
    assert len(res.to_dict(arrays=True)["estimates"]) == res.n_trajectories


BAD = [
    (dict(budget=0), "budget"),
    (dict(budget=10.5), "budget"),
    (dict(method="nope"), "unknown method"),
    (dict(method="uniform", param=None), "needs param"),
    (dict(method="uniform", param=2.5), "integer"),
    (dict(method="adaptive", param=-1.0), "tol"),
    (dict(gamma=0.0), "gamma"),
    (dict(confidence=1.5), "confidence"),
    (dict(seed=-1), "seed"),
    (dict(reward=3), "reward"),
    (dict(method="auto", param=1.5), "pilot_fraction"),
    (dict(method="causal", param=0.1, options={"accept": "coarse"}), "option 'accept' does not apply"),
    (dict(method="adaptive-coarse", param=0.1, options={"accept": "fine"}), "accept"),
    (dict(dt=-1.0), "dt"),
]


@pytest.mark.parametrize("kw, match", BAD)
def test_bad_arguments_name_themselves(kw, match):
    args = dict(budget=100, method="uniform", param=4, horizon=H)
    args.update(kw)
    with pytest.raises(InvalidArgument, match=match):
        evaluate("Pendulum-v1", pd_policy, **args)


def test_no_trajectory_fits():
    res = evaluate("Pendulum-v1", pd_policy, budget=5, method="uniform", param=1, horizon=H, seed=0)
    assert res.n_trajectories == 0 and np.isnan(res.value) and res.points_used == 0


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "user_defs.py").write_text(
        "import numpy as np\n"
        "N = [0]\n"
        "def policy(obs, t=None):\n"
        "    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)\n"
        "def reward(obs, action, next_obs):\n"
        "    N[0] += len(obs)\n"
        "    return -np.abs(obs[:, 2]).astype(np.float64)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    import sys

    sys.modules.pop("user_defs", None)


def test_cli_prints_the_estimate_and_json_on_the_last_line(user_module, capsys):
    import json

    from mcquad.cli import main

    argv = [
        "evaluate",
        "Pendulum-v1",
        "--policy",
        f"{user_module}/user_defs.py:policy",
        "--budget",
        "300",
        "--method",
        "global",
        "--param",
        "9",
        "--reward",
        "user_defs:reward",
        "--env-kwarg",
        f"max_episode_steps={H}",
        "--seed",
        "4",
        "--json",
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    d = json.loads(captured.out)  # stdout is the JSON object alone
    assert d["method"] == "global" and d["param"] == 9 and d["points_used"] <= 300
    err = captured.err  # the summary (and the progress bar) went to stderr
    assert "return (gamma per step)" in err and "% interval [" in err and " trajectories, " in err
    assert d["value_kind"] == "return" and d["seed"] == 4 and d["env_kwargs"] == {"max_episode_steps": H}
    assert d["policy"] == f"{user_module}/user_defs.py:policy" and d["env"] == "Pendulum-v1"
    assert d["version"] == mcquad.__version__ and "estimates" not in d
    import user_defs

    assert user_defs.N[0] == d["points_used"]
    want = evaluate(
        "Pendulum-v1",
        "user_defs:policy",
        budget=300,
        method="global",
        param=9,
        seed=4,
        reward=user_defs.reward,
        env_kwargs={"max_episode_steps": H},
    )
    assert d["value"] == want.value


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--method", "uniform"], "needs param"),
        (["--policy", "nope.py:policy"], "no file"),
        (["--reward", "user_defs:nope"], "no attribute"),
        (["--budget", "0"], "budget"),
        (["--env-kwarg", "nope=1"], "env kwargs"),
        (["--env-kwargs", "nope=1"], "env kwargs"),  # the old spelling still works
        (["--value", "sum"], "invalid choice"),
    ],
)
def test_cli_bad_input_is_one_line(user_module, capsys, extra, match):
    from mcquad.cli import main

    argv = ["evaluate", "Pendulum-v1", "--policy", "user_defs:policy", "--budget", "100"] + extra
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err


def test_env_instance_runs_its_episodes_one_after_another():
    a = evaluate(gymnasium.make("Pendulum-v1", max_episode_steps=H), pd_policy, budget=150, method="global",
                 param=5, reward=cost, seed=0)
    b = evaluate("Pendulum-v1", pd_policy, budget=150, method="global", param=5, reward=cost, horizon=H,
                 seed=0)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    assert a.env == "Pendulum-v1" and a.n_trajectories == 30


def test_a_horizon_beyond_memory_is_simulated_in_fewer_starts_at_a_time_or_refused(monkeypatch):
    """A rollout reserves its whole horizon per start: evaluate simulates as many starts at a time as fit
    (the same estimate) and refuses, in one line, a horizon of which one trajectory does not fit."""
    from mcquad import memory
    from mcquad.collect import STEP_BYTES
    from mcquad.errors import InvalidArgument

    kw = dict(budget=400, method="uniform", param=4, seed=3, env_kwargs={"refine": 2}, horizon=10**5,
              progress=False)
    whole = evaluate("mcquad/CartPole-v0", "cartpole/drop", **kw)
    monkeypatch.setattr(memory, "available_memory", lambda: 2 * 2 * STEP_BYTES * 10**5)  # two starts a chunk
    few = evaluate("mcquad/CartPole-v0", "cartpole/drop", **kw)
    assert few.value == whole.value and few.points_used == whole.points_used
    assert few.n_trajectories == whole.n_trajectories
    monkeypatch.setattr(memory, "available_memory", lambda: 10**6)
    with pytest.raises(InvalidArgument, match=r"trajectory of 100,000 fine steps .* needs about 2 MB"):
        evaluate("mcquad/CartPole-v0", "cartpole/drop", **kw)
