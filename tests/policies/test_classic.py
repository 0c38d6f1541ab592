"""The shipped classic-control policies: interface and behaviour in the fine-step envs."""

import numpy as np
import pytest

from mcquad.envs.classic import CartPoleEnv, MountainCarEnv
from mcquad.errors import InvalidArgument
from mcquad.policies import available, load
from mcquad.policies.classic import CartPoleBalance, cartpole_lqr_gain

NAMES = {"cartpole/balance": 4, "cartpole/drop": 4, "mountaincar/energy": 2}
SEEDS20 = np.arange(20)


@pytest.mark.parametrize("name, dim", NAMES.items())
def test_interface(name, dim):
    assert name in available()
    pol = load(name)
    assert pol.name == name and pol.needs_time == (name == "cartpole/drop")
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=(7, dim)).astype(np.float32)
    actions = pol(obs, np.zeros(7))
    assert actions.dtype == np.int64 and actions.shape == (7,)
    # a row's action does not depend on the batch it is in
    assert all(pol(obs[i:i + 1], np.zeros(1))[0] == actions[i] for i in range(7))
    with pytest.raises(InvalidArgument, match="obs"):
        pol(obs[:, :1], np.zeros(7))


def test_drop_needs_t():
    pol = load("cartpole/drop")
    obs = np.zeros((3, 4))
    with pytest.raises(InvalidArgument, match=r"\bt\b"):
        pol(obs)
    with pytest.raises(InvalidArgument, match=r"\bt\b"):
        pol(obs, np.zeros(2))
    obs = np.random.default_rng(1).uniform(-0.1, 0.1, size=(50, 4))
    assert np.array_equal(pol(obs, np.full(50, 0.5)), load("cartpole/balance")(obs))
    assert not pol(obs, np.full(50, 0.9)).any()


def test_lqr_gain_stabilises_the_linearisation():
    # the sign of K is such that force = -K.s pushes the cart under a pole leaning right
    k = cartpole_lqr_gain()
    assert k[2] < 0
    assert CartPoleBalance()(np.array([[0.0, 0.0, 0.05, 0.0]]))[0] == 1


@pytest.mark.parametrize("refine", [1, 10, 100])
def test_balance_never_falls(refine):
    rewards = CartPoleEnv.rollout_batch(SEEDS20, load("cartpole/balance"), refine=refine)
    assert [len(r) for r in rewards] == [500 * refine] * len(SEEDS20)


@pytest.mark.parametrize("refine, min_distinct", [(10, 3), (100, 10)])
def test_drop_falls_shortly_after_drop_time(refine, min_distinct):
    rewards = CartPoleEnv.rollout_batch(SEEDS20, load("cartpole/drop"), refine=refine)
    fall_time = np.array([len(r) for r in rewards]) * CartPoleEnv.fine_dt(refine=refine)
    # pushing left from balance tips the pole past 12 degrees in a fraction of a second
    assert np.all(fall_time > 0.9) and np.all(fall_time < 1.5)
    # the start state decides the fall time (spread of a few ms, so coarse steps tie)
    assert len(np.unique(fall_time)) >= min_distinct


def test_energy_reaches_goal():
    horizon = 200 * 100
    rewards = MountainCarEnv.rollout_batch(np.arange(100), load("mountaincar/energy"), refine=100)
    reached = np.array([len(r) < horizon for r in rewards])
    assert reached.mean() >= 0.95
