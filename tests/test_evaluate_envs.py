"""Envs as users have them: ids, Env instances, factories, vector envs; time limits; progress."""

import gymnasium
import numpy as np
import pytest

from mcquad.errors import InvalidArgument
from mcquad.evaluate import evaluate
from mcquad.testing.reference import plain_returns

EVERY = dict(method="uniform", param=1)


def pd(obs, t=None):
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


def loop_returns(make, seeds):
    return plain_returns(make(), lambda o: pd(o[None])[0], seeds)[0]


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_vector_env_sub_envs_are_the_batch(kind):
    venv = gymnasium.make_vec("Pendulum-v1", num_envs=3, vectorization_mode=kind,
                              vector_kwargs={} if kind == "sync" else {"shared_memory": False},
                              max_episode_steps=30)
    try:
        res = evaluate(venv, pd, budget=30 * 7, seed=4, **EVERY)  # 7 seeds: waves of 3, 3 and 1 (padded)
    finally:
        venv.close()
    assert res.n_trajectories == 7 and res.env == "Pendulum-v1"
    want = loop_returns(lambda: gymnasium.make("Pendulum-v1", max_episode_steps=30), res.seeds)
    np.testing.assert_allclose(res.estimates, want, rtol=1e-12)


def test_vector_env_with_terminations_and_a_reward_fn():
    # CartPole episodes end at their own lengths: each sub-env's first episode only
    def policy(obs):
        return (obs[:, 2] > 0).astype(np.int64)

    def reward(obs, action, next_obs):
        return np.abs(next_obs[:, 0]).astype(np.float64)

    venv = gymnasium.make_vec("CartPole-v1", num_envs=4, vectorization_mode="sync")
    res = evaluate(venv, policy, budget=20_000, seed=0, reward=reward, **EVERY)
    venv.close()
    env = gymnasium.make("CartPole-v1")
    for s, est in zip(res.seeds[:6], res.estimates):
        obs, _ = env.reset(seed=int(s))
        total, done = 0.0, False
        while not done:
            obs, _, term, trunc, _ = env.step(int(obs[2] > 0))
            total += abs(float(obs[0]))
            done = term or trunc
        assert est == pytest.approx(total, rel=1e-6)


def cart(obs, t=None):
    return (obs[..., 2] > 0).astype(np.int64)


@pytest.mark.parametrize("kind", [gymnasium.vector.SyncVectorEnv, gymnasium.vector.AsyncVectorEnv])
def test_each_vector_env_trajectory_is_its_own_seeds_episode(kind):
    # CartPole's episodes end at their own lengths, and 7 seeds make waves of 3, 3 and a padded 1:
    # every trajectory equals reset(seed=its reported seed) on a single env, bitwise
    venv = kind([lambda: gymnasium.make("CartPole-v1")] * 3)
    try:
        res = evaluate(venv, cart, budget=100_000, seed=11, horizon=60, **EVERY)
    finally:
        venv.close()
    assert res.n_trajectories >= 7
    assert list(res.seeds) == list(range(11, 11 + res.n_trajectories))
    want = plain_returns(gymnasium.make("CartPole-v1", max_episode_steps=60), lambda o: int(o[2] > 0), res.seeds)[0]
    np.testing.assert_array_equal(res.estimates, want)


def test_a_vector_env_taking_one_seed_for_all_is_refused_in_one_line():
    venv = gymnasium.make_vec("CartPole-v1", num_envs=3, vectorization_mode="vector_entry_point")
    with pytest.raises(InvalidArgument, match=r"takes no seed per sub-env .*SyncVectorEnv") as e:
        evaluate(venv, cart, budget=1000, seed=0, **EVERY)
    assert "\n" not in str(e.value)
    venv.close()


def test_a_vector_env_policys_non_finite_actions_are_never_stepped():
    from mcquad.errors import UserCodeError

    venv = gymnasium.make_vec("Pendulum-v1", num_envs=2, vectorization_mode="sync")
    with pytest.raises(UserCodeError, match="non-finite action"):
        evaluate(venv, lambda obs: np.full((len(obs), 1), np.nan), budget=1000, seed=0, **EVERY)
    venv.close()


class NoLimit(gymnasium.Env):
    observation_space = gymnasium.spaces.Box(-1, 1, (1,))
    action_space = gymnasium.spaces.Box(-1, 1, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.steps = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.steps += 1
        return np.zeros(1, np.float32), 1.0, False, False, {}


def test_an_env_without_a_time_limit_is_refused_before_simulating():
    env = NoLimit()
    with pytest.raises(InvalidArgument, match="no time limit.*pass horizon"):
        evaluate(env, lambda obs: np.zeros((len(obs), 1)), budget=100, seed=0, **EVERY)
    assert not hasattr(env, "steps")  # not even reset
    res = evaluate(NoLimit, lambda obs: np.zeros((len(obs), 1)), budget=100, seed=0, horizon=10, **EVERY)
    assert res.value == 10.0
    wrapped = gymnasium.wrappers.TimeLimit(NoLimit(), 5)  # a TimeLimit wrapper is a limit
    assert evaluate(wrapped, lambda obs: np.zeros((len(obs), 1)), budget=20, seed=0, **EVERY).value == 5.0


def test_envs_are_built_once():
    made = []

    def make():
        made.append(1)
        return gymnasium.make("Pendulum-v1", max_episode_steps=20)

    res = evaluate(make, pd, budget=20 * 100, seed=0, interval="mc", **EVERY)  # no probe trajectories
    assert res.n_trajectories == 100
    # a first chunk of 16, then the 84 the rest of the budget buys: the larger chunk's Envs serve
    # both, plus the one that reads the env's dt
    assert len(made) == 84 + 1


def test_dt_is_honoured_where_the_env_has_none_and_refused_where_it_differs_from_its_own():
    # CartPole-v1 has no unwrapped.dt: the given one is its time step (an integral of 1s is L - 1 steps of dt)
    one = evaluate("CartPole-v1", cart, budget=2000, seed=0, value="integral", dt=1.0, **EVERY)
    half = evaluate("CartPole-v1", cart, budget=2000, seed=0, value="integral", dt=0.5, **EVERY)
    assert half.dt == 0.5 and one.dt == 1.0
    np.testing.assert_array_equal(half.estimates, 0.5 * one.estimates)
    # Pendulum-v1 integrates its dynamics with its own 0.05 s: that one is accepted, another is not
    assert evaluate("Pendulum-v1", pd, budget=400, seed=0, dt=0.05, horizon=20, **EVERY).dt == 0.05
    own = r"dt 0.1: env 'Pendulum-v1' has its own time step \(unwrapped.dt = 0.05\)"
    with pytest.raises(InvalidArgument, match=own):
        evaluate("Pendulum-v1", pd, budget=400, seed=0, dt=0.1, horizon=20, **EVERY)
    # an mcquad env's samples are its fine steps, with or without a reward function
    for reward in (None, lambda o, a, n: np.ones(len(o))):
        with pytest.raises(InvalidArgument, match=r"env 'mcquad/CartPole-v0' has its own time step"):
            evaluate("mcquad/CartPole-v0", cart, budget=400, seed=0, dt=0.02, reward=reward, **EVERY)
        assert evaluate("mcquad/CartPole-v0", cart, budget=400, seed=0, dt=1.0, reward=reward, **EVERY).dt == 1.0


@pytest.mark.parametrize("env", ["mcquad/CartPole-v0", "Pendulum-v1", "CartPole-v1"])
@pytest.mark.parametrize("dt", ["nan", "inf", "0", "-0.5"])
def test_cli_dt_that_is_not_a_positive_finite_number_is_one_line(capsys, env, dt):
    from mcquad.cli import main

    argv = ["evaluate", env, "--policy", "tests.test_evaluate_envs:cart" if "Cart" in env else
            "tests.test_evaluate_envs:pd", "--budget", "100", "--method", "uniform", "--param", "1",
            "--seed", "0", "--quiet", f"--dt={dt}"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dt must be a positive finite number" in err, err


def test_cli_dt_other_than_the_envs_own_is_one_line(capsys):
    from mcquad.cli import main

    argv = ["evaluate", "Pendulum-v1", "--policy", "tests.test_evaluate_envs:pd", "--budget", "100",
            "--method", "uniform", "--param", "1", "--seed", "0", "--quiet", "--dt", "0.01"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "own time step (unwrapped.dt = 0.05)" in err, err


def test_progress_bar_and_quiet(capsys):
    from mcquad.cli import main

    argv = ["evaluate", "Pendulum-v1", "--policy", "tests.test_evaluate_envs:pd", "--budget", "400",
            "--method", "uniform", "--param", "4", "--seed", "0", "--env-kwarg", "max_episode_steps=40"]
    assert main(argv) == 0
    assert "evaluate" in capsys.readouterr().err  # tqdm draws on stderr
    assert main(argv + ["--quiet"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("reward", [None, lambda obs, action, next_obs: np.ones(len(obs))])
def test_progress_moves_before_the_first_observation_is_charged_whatever_the_budget(capsys, reward):
    calls = []

    def policy(obs, t=None):  # stops the evaluation after a few steps of its first chunk
        calls.append(1)
        if len(calls) > 6:
            raise RuntimeError("enough")
        return pd(obs)

    policy.batched = True
    with pytest.raises(InvalidArgument, match="enough"):
        evaluate("Pendulum-v1", policy, budget=2**40, seed=0, reward=reward, progress=True, **EVERY)
    err = capsys.readouterr().err
    assert f"0/{2**40}" in err and "steps=16" in err, err  # a first chunk of 16 trajectories
    with pytest.raises(InvalidArgument, match="enough"):
        calls.clear()
        evaluate("Pendulum-v1", policy, budget=2**40, seed=0, reward=reward, progress=False, **EVERY)
    assert capsys.readouterr().err == ""


def test_an_mcquad_mujoco_env_keeps_its_times_with_a_reward_function():
    # its samples are fine steps (dt 1) whether the native simulator or the Env steps it, and the
    # policy's t is in seconds (unwrapped.dt = 0.001) on both
    seen = {}

    def policy(obs, t):
        seen.setdefault(len(seen), np.asarray(t).max())
        return np.zeros((len(obs), 1))

    native = evaluate("mcquad/InvertedDoublePendulum-v0", policy, budget=40, seed=0, horizon=20, **EVERY)
    lazy = evaluate("mcquad/InvertedDoublePendulum-v0", policy, budget=40, seed=0, horizon=20,
                    reward=lambda o, a, n: np.ones(len(o)), value="integral", **EVERY)
    assert native.dt == lazy.dt == 1.0
    assert lazy.estimates[0] == 19.0  # the trapezoid of 20 ones, one unit per sample
    assert max(seen.values()) == pytest.approx(19 * 0.001)
