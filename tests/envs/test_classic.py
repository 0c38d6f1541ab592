"""CartPole / MountainCar at a fine step: against Gymnasium's own envs, and batched vs Env."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mcquad  # noqa: F401  (registers mcquad/ ids)
from mcquad.collect import collect
from mcquad.envs import check_batched_env
from mcquad.envs.classic import THETA_THRESHOLD, CartPoleEnv, MountainCarEnv
from mcquad.errors import InvalidArgument
from mcquad.policies import load
from mcquad.policies.classic import CartPoleDrop

ENVS = [  # (our id, Gymnasium's id, our class, number of actions)
    ("mcquad/CartPole-v0", "CartPole-v1", CartPoleEnv, 2),
    ("mcquad/MountainCar-v0", "MountainCar-v0", MountainCarEnv, 3),
]


def _random_state(cls, rng, kind):
    """A state anywhere (kind 1), near a wall/edge (kind 3, so clipping and termination happen)."""
    if cls is CartPoleEnv:
        return rng.uniform([-2.3, -2.0, -0.2, -2.0], [2.3, 2.0, 0.2, 2.0])
    if kind == 1:
        return np.array([rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)])
    return rng.choice([[-1.15, -0.06], [0.45, 0.04]]) + rng.uniform(-0.01, 0.01, size=2)


@pytest.mark.parametrize("ours, theirs, cls, n_actions", ENVS)
def test_reset_matches_gymnasium(ours, theirs, cls, n_actions):
    env, ref = gymnasium.make(ours), gymnasium.make(theirs)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        ref_obs, _ = ref.reset(seed=seed)
        assert obs.dtype == np.float32 and np.array_equal(obs, ref_obs)
        assert np.array_equal(env.unwrapped.state, ref.unwrapped.state)
    assert np.array_equal(cls.start_states([3, 7])[1], (ref.reset(seed=7), ref.unwrapped.state)[1])
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space


@pytest.mark.parametrize("ours, theirs, cls, n_actions", ENVS)
def test_refine_1_agrees_step_for_step_with_gymnasium(ours, theirs, cls, n_actions):
    env, ref = gymnasium.make(ours, refine=1), gymnasium.make(theirs)
    rng = np.random.default_rng(0)
    n_terminated = 0
    for episode in range(40):
        env.reset(seed=episode)
        ref.reset(seed=episode)
        if episode % 2:  # from a set state, not only from resets
            state = _random_state(cls, rng, episode % 4)
            env.unwrapped.state = state.copy()
            ref.unwrapped.state = state.copy()
        for _ in range(200):
            a = int(rng.integers(n_actions))
            obs, r, term, trunc, _ = env.step(a)
            ref_obs, ref_r, ref_term, _, _ = ref.step(a)
            # bit for bit: the same floating-point operations in the same order
            assert np.array_equal(obs, ref_obs)
            state, ref_state = (np.asarray(e.unwrapped.state, float) for e in (env, ref))
            assert np.array_equal(state, ref_state)
            assert (r, term) == (ref_r, ref_term)
            if term:
                n_terminated += 1
                break
    assert n_terminated >= 5  # the comparison covered terminations


def test_mountaincar_left_wall_and_goal():
    env = MountainCarEnv(refine=1)
    env.reset(seed=0)
    env.unwrapped.state = (-1.19, -0.05)  # a tuple, as Gymnasium's own step leaves it
    obs, *_ = env.step(0)
    assert obs[0] == np.float32(-1.2) and obs[1] == 0.0
    env.unwrapped.state = (0.49, 0.05)
    _, r, term, trunc, _ = env.step(2)
    assert term and not trunc and r == -1.0


@pytest.mark.parametrize("ours, theirs, cls, n_actions", ENVS)
@pytest.mark.parametrize("kwargs", [{}, {"refine": 1}, {"refine": 7}])
def test_check_env(ours, theirs, cls, n_actions, kwargs):
    with warnings.catch_warnings():
        # Gymnasium's own CartPole has the same infinite velocity bounds.
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(gymnasium.make(ours, **kwargs).unwrapped)


def test_fine_dt_and_horizon():
    assert CartPoleEnv.fine_dt(refine=100) == 0.02 / 100 == CartPoleEnv(refine=100).tau
    assert MountainCarEnv.fine_dt(refine=4) == 0.25
    env = CartPoleEnv(refine=3)
    assert env.horizon == 1500 and MountainCarEnv(refine=3).horizon == 600
    env = CartPoleEnv(refine=2, horizon=5)
    env.reset(seed=0)
    flags = [env.step(i % 2)[3] for i in range(5)]
    assert flags == [False] * 4 + [True]


def test_smooth_reward_is_the_angle_formula():
    env = CartPoleEnv(refine=10, reward="smooth")
    env.reset(seed=0)
    env.unwrapped.state = np.array([0.0, 0.0, 0.1, 0.3])
    _, r, *_ = env.step(1)
    theta = env.unwrapped.state[2]
    assert r == pytest.approx(math.sqrt((THETA_THRESHOLD**2 - theta**2) / THETA_THRESHOLD**2), rel=1e-15)
    env.unwrapped.state = np.array([0.0, 0.0, 0.3, 0.0])  # beyond 12°: clipped at 0, terminated
    _, r, term, *_ = env.step(1)
    assert r == 0.0 and term


class _Chaotic:
    """A deterministic per-row policy whose actions flip often, so episodes end at many times."""

    needs_time = False

    def __init__(self, n_actions):
        self.n_actions = n_actions

    def __call__(self, obs, t=None):
        return (np.floor(np.abs(obs[:, 0]) * 1e4 + np.abs(obs[:, 1]) * 1e3).astype(np.int64)) % self.n_actions


CASES = [  # (class, policy, env kwargs, horizon); None: a probe policy of check_batched_env
    (CartPoleEnv, "cartpole/drop", {"refine": 5}, None),
    (CartPoleEnv, "cartpole/drop", {"refine": 10, "reward": "smooth"}, None),
    (CartPoleEnv, "cartpole/balance", {"refine": 5, "reward": "smooth"}, 800),
    (CartPoleEnv, _Chaotic(2), {"refine": 10, "reward": "smooth"}, None),
    (CartPoleEnv, None, {"refine": 1}, 200),
    (MountainCarEnv, "mountaincar/energy", {"refine": 5}, None),
    (MountainCarEnv, _Chaotic(3), {"refine": 2}, 300),
    (MountainCarEnv, None, {"refine": 3}, 300),
]


@pytest.mark.parametrize("cls, policy, kwargs, horizon", CASES)
def test_batched_env_protocol(cls, policy, kwargs, horizon):
    # bit for bit against Env.step, batch invariant, seeds/horizon/progress handled
    policy = load(policy) if isinstance(policy, str) else policy
    batched = check_batched_env(cls, policy, seeds=[0, 1, 5, 12, 99, 1234], horizon=horizon, **kwargs)
    if isinstance(policy, CartPoleDrop):
        assert len({len(r) for r in batched}) > 1  # the check covered terminations at different steps


@pytest.mark.parametrize("cls, policy, kwargs", [
    (CartPoleEnv, "cartpole/drop", {"reward": "smooth"}),
    (MountainCarEnv, "mountaincar/energy", {}),
])
def test_batched_equals_env_at_refine_100(cls, policy, kwargs):
    check_batched_env(cls, load(policy), seeds=[3, 42], horizon=None, refine=100, **kwargs)


def test_collect_uses_the_batched_simulator():
    ts = collect("mcquad/CartPole-v0", "cartpole/drop", 4, seed0=10, env_kwargs={"refine": 5},
                 engine="serial", progress=False)
    ref = CartPoleEnv.rollout_batch(range(10, 14), load("cartpole/drop"), refine=5)
    assert len(ts) == 4 and all(np.array_equal(ts[i], ref[i]) for i in range(4))
    assert ts.meta["fine_dt_seconds"] == 0.02 / 5


@pytest.mark.parametrize("refine", [0, -1, 1.5, True, "10", None])
@pytest.mark.parametrize("cls", [CartPoleEnv, MountainCarEnv])
def test_bad_refine(cls, refine):
    with pytest.raises(InvalidArgument, match="refine"):
        cls(refine=refine)
    with pytest.raises(InvalidArgument, match="refine"):
        cls.rollout_batch([0], load("cartpole/balance"), refine=refine)
    with pytest.raises(InvalidArgument, match="refine"):
        cls.fine_dt(refine=refine)


@pytest.mark.parametrize("reward", ["bogus", "", None, 1])
def test_bad_reward(reward):
    with pytest.raises(InvalidArgument, match="reward"):
        gymnasium.make("mcquad/CartPole-v0", reward=reward)
    with pytest.raises(InvalidArgument, match="reward"):
        CartPoleEnv.rollout_batch([0], load("cartpole/balance"), reward=reward)
    with pytest.raises(InvalidArgument, match="reward"):
        CartPoleEnv.fine_dt(reward=reward)


def test_bad_batch_arguments():
    pol = load("cartpole/balance")
    with pytest.raises(InvalidArgument, match="colour"):
        MountainCarEnv.rollout_batch([0], pol, colour="red")
    with pytest.raises(InvalidArgument, match="action"):
        CartPoleEnv.rollout_batch([0, 1], lambda obs, t: np.full(len(obs), 2), refine=1)
    with pytest.raises(InvalidArgument, match="policy"):
        CartPoleEnv.rollout_batch([0, 1], lambda obs, t: np.zeros(1, dtype=np.int64), refine=1)
    env = CartPoleEnv()
    env.reset(seed=0)
    with pytest.raises(InvalidArgument, match="action"):
        env.step(3)
