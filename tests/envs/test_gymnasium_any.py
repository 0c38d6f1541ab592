"""Any Gymnasium env through the batched-env contract: bitwise what stepping the Env gives."""

import gymnasium
import numpy as np
import pytest

from mcquad.collect import collect
from mcquad.envs import env_class
from mcquad.envs.gymnasium_any import GymnasiumBatched, adapter
from mcquad.errors import InvalidArgument


def pd_policy(obs, t=None):
    """Pendulum: push against the angle and the angular velocity (batched)."""
    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)


def cart_policy(obs, t=None):
    """CartPole-v1: push toward the pole's lean (batched, integer actions)."""
    return (obs[:, 2] + 0.3 * obs[:, 3] > 0).astype(np.int64)


def by_hand(env_id, policy, seed, **kw):
    """The slow reference: one Env, one step at a time, the policy on a batch of one."""
    env = gymnasium.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    rewards, observations, actions = [], [], []
    while True:
        a = np.asarray(policy(obs[None], np.zeros(1)))[0]
        observations.append(obs)
        actions.append(a)
        obs, r, term, trunc, _ = env.step(a.item() if a.ndim == 0 else a)
        rewards.append(r)
        if term or trunc:
            return np.array(rewards), np.array(observations), np.array(actions), obs, term, trunc


@pytest.mark.parametrize("env_id, policy", [("Pendulum-v1", pd_policy), ("CartPole-v1", cart_policy)])
def test_rollout_equals_stepping_the_env(env_id, policy):
    cls = env_class(env_id)
    assert issubclass(cls, GymnasiumBatched)
    seeds = np.array([0, 3, 7])
    got = cls.rollout_batch(seeds, policy)
    eps = cls.rollout_record(seeds, policy)
    for s, r, ep in zip(seeds, got, eps):
        want, obs, acts, last, term, trunc = by_hand(env_id, policy, int(s))
        np.testing.assert_array_equal(r, want)
        np.testing.assert_array_equal(ep.rewards, want)
        np.testing.assert_array_equal(ep.obs, obs)
        np.testing.assert_array_equal(ep.actions.reshape(acts.shape), acts)
        np.testing.assert_array_equal(ep.next_obs[:-1], ep.obs[1:])
        np.testing.assert_array_equal(ep.next_obs[-1], last)
        assert (ep.terminated, ep.truncated) == (term, trunc)


def test_termination_and_truncation_as_gymnasium_reports_them():
    cart = env_class("CartPole-v1").rollout_record(np.arange(4), cart_policy, horizon=None)
    lazy = env_class("CartPole-v1").rollout_record(np.arange(4), lambda o, t=None: np.zeros(len(o), np.int64))
    assert all(e.terminated and not e.truncated for e in lazy)  # always pushing left: the pole falls
    assert {len(e) for e in lazy} != {500}
    pend = env_class("Pendulum-v1").rollout_record(np.arange(2), pd_policy)
    assert all(e.truncated and not e.terminated and len(e) == 200 for e in pend)
    assert all(len(e) <= 500 for e in cart)
    short = env_class("Pendulum-v1").rollout_batch(np.arange(2), pd_policy, horizon=17)
    assert [len(r) for r in short] == [17, 17]


def test_dt_from_the_env_else_given_else_one_with_a_notice(capsys):
    assert env_class("Pendulum-v1").fine_dt() == 0.05
    assert env_class("Hopper-v5").fine_dt(frame_skip=1) == pytest.approx(0.002)
    assert adapter("MountainCarContinuous-v0", dt=0.1).trajectory_dt() == 0.1
    assert env_class("MountainCarContinuous-v0").fine_dt() == 1.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "MountainCarContinuous-v0" in err and "dt = 1" in err
    env_class("MountainCarContinuous-v0").fine_dt()
    assert capsys.readouterr().err == ""  # once


def test_env_instance_and_factory():
    want = env_class("Pendulum-v1").rollout_batch(np.arange(3), pd_policy)
    inst = adapter(gymnasium.make("Pendulum-v1"))
    fact = adapter(lambda **kw: gymnasium.make("Pendulum-v1", **kw), name="my-pendulum")
    assert fact.env_id == "my-pendulum" and fact.fine_dt() == 0.05
    for cls in (inst, fact):
        for a, b in zip(cls.rollout_batch(np.arange(3), pd_policy), want):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(InvalidArgument, match="Env instance"):
        inst.rollout_batch(np.arange(1), pd_policy, g=9.0)
    slow = fact.rollout_batch(np.arange(1), pd_policy, g=2.0)[0]
    assert not np.array_equal(slow, want[0])  # env kwargs reach the factory


def test_single_observation_policy_is_detected():
    def single(obs, t=None):  # one (3,) observation -> one (1,) action; a batch would break obs[1]
        return np.clip([-8.0 * obs[1] - 2.0 * obs[2]], -2.0, 2.0)

    cls = env_class("Pendulum-v1")
    for a, b in zip(cls.rollout_batch(np.arange(2), single), cls.rollout_batch(np.arange(2), pd_policy)):
        np.testing.assert_allclose(a, b, rtol=1e-6)


BAD = [
    (lambda o, t=None: np.zeros((len(o), 2)), "shape"),
    (lambda o, t=None: np.full(len(o), 0.5), "non-integer"),
]


@pytest.mark.parametrize("policy, match", BAD)
def test_bad_actions_name_the_problem(policy, match):
    with pytest.raises(InvalidArgument, match=match):
        env_class("CartPole-v1").rollout_batch(np.arange(2), policy)


def test_unknown_ids_and_bad_kwargs():
    with pytest.raises(InvalidArgument, match="neither an mcquad env"):
        env_class("Nope-v9")
    with pytest.raises(InvalidArgument, match="env kwargs"):
        env_class("Pendulum-v1").rollout_batch(np.arange(1), pd_policy, no_such_kwarg=1)


def test_collect_any_gymnasium_id(tmp_path):
    (tmp_path / "pend_policy.py").write_text(
        "import numpy as np\n"
        "def policy(obs, t=None):\n"
        "    return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)\n"
    )
    ts = collect("Pendulum-v1", f"{tmp_path}/pend_policy.py:policy", 3, seed0=5, progress=False)
    assert ts.dt == 0.05 and list(ts.seeds) == [5, 6, 7]
    for s in range(3):
        np.testing.assert_array_equal(ts[s], by_hand("Pendulum-v1", pd_policy, 5 + s)[0])
