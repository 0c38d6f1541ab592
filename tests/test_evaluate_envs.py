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


def test_progress_bar_and_quiet(capsys):
    from mcquad.cli import main

    argv = ["evaluate", "Pendulum-v1", "--policy", "tests.test_evaluate_envs:pd", "--budget", "400",
            "--method", "uniform", "--param", "4", "--seed", "0", "--env-kwarg", "max_episode_steps=40"]
    assert main(argv) == 0
    assert "evaluate" in capsys.readouterr().err  # tqdm draws on stderr
    assert main(argv + ["--quiet"]) == 0
    assert capsys.readouterr().err == ""
