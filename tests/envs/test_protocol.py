"""check_batched_env catches each way a batched simulator can break the protocol."""

import numpy as np
import pytest

from mcquad.envs import BatchedEnv, check_batched_env, env_class, env_ids
from mcquad.envs.checker import BatchedEnvError
from mcquad.envs.classic import CartPoleEnv
from mcquad.envs.protocol import check_horizon, check_seeds
from mcquad.errors import InvalidArgument


def _broken(**overrides):
    """CartPoleEnv with its batched simulator wrapped by ``overrides["rollout"](seeds, rewards)``."""
    wrap = overrides.pop("rollout", None)

    class Broken(CartPoleEnv):
        pass

    for k, v in overrides.items():
        setattr(Broken, k, v)
    if wrap is not None:
        real = CartPoleEnv.rollout_batch.__func__

        def rollout_batch(cls, seeds, policy, **kw):
            return wrap(seeds, real(cls, seeds, policy, **kw))

        Broken.rollout_batch = classmethod(rollout_batch)
    return Broken


def _batch_size_dependent(seeds, out):  # last-bit differences that depend on the batch
    return [r + 1e-12 * len(out) for r in out]


@pytest.mark.parametrize("overrides, rtol, check", [
    ({"rollout": _batch_size_dependent}, 0.0, "env.step"),
    ({"rollout": _batch_size_dependent}, 1e-9, "batch invariance"),  # within tolerance of env.step
    ({"rollout": lambda seeds, out: [r[:-1] if len(r) > 1 else r for r in out]}, 0.0, "termination"),
    ({"rollout": lambda seeds, out: [r.astype(np.int64) for r in out]}, 0.0, "output"),
    ({"rollout": lambda seeds, out: out[:-1]}, 0.0, "output"),
    ({"default_engine": "threads"}, 0.0, "default_engine"),
    ({"default_chunk_size": 0}, 0.0, "default_chunk_size"),
    ({"reward_dtype": np.int32}, 0.0, "reward_dtype"),
])
def test_the_checker_finds_broken_simulators(overrides, rtol, check):
    with pytest.raises(BatchedEnvError, match=check):
        check_batched_env(_broken(**overrides), seeds=range(4), horizon=50, rtol=rtol, refine=2)
    check_batched_env(CartPoleEnv, seeds=range(4), horizon=50, rtol=rtol, refine=2)  # the unbroken one passes


def test_progress_and_bad_arguments_are_checked():
    def no_progress(cls, seeds, policy, *, on_steps=None, **kw):
        return CartPoleEnv.rollout_batch.__func__(cls, seeds, policy, **kw)

    with pytest.raises(BatchedEnvError, match="on_steps"):
        check_batched_env(_broken(rollout_batch=classmethod(no_progress)), seeds=range(3), horizon=20)

    def lax(cls, seeds, policy, *, horizon=None, **kw):
        return CartPoleEnv.rollout_batch.__func__(cls, np.abs(np.asarray(seeds, int)), policy,
                                                  horizon=horizon, **kw)

    with pytest.raises(BatchedEnvError, match="bad seeds"):
        check_batched_env(_broken(rollout_batch=classmethod(lax)), seeds=range(3), horizon=20)


def test_every_registered_env_class_has_the_protocol():
    for env_id in env_ids():
        try:
            cls = env_class(env_id)
        except ImportError:  # an optional extra (mujoco) is not installed
            continue
        assert isinstance(cls, BatchedEnv), env_id


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "10", np.float64(3)])
def test_check_horizon(bad):
    with pytest.raises(InvalidArgument, match="horizon"):
        check_horizon(bad)
    assert check_horizon(None) is None and check_horizon(np.int32(7)) == 7


@pytest.mark.parametrize("bad", [[-1], [0.5], [[0, 1]], ["a"], 3])
def test_check_seeds(bad):
    with pytest.raises(InvalidArgument, match="seeds"):
        check_seeds(bad)
    assert check_seeds([]).dtype == np.int64 and list(check_seeds(np.array([3, 1], np.uint8))) == [3, 1]


def test_an_env_without_a_horizon_needs_one():
    from mcquad.envs import BatchedEnvBase

    class NoHorizon(BatchedEnvBase):
        horizon = None

    with pytest.raises(InvalidArgument, match="pass horizon"):
        NoHorizon.trajectory_steps()
    assert NoHorizon.trajectory_steps(12) == 12
