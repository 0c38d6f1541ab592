"""The paper-setting evaluator: its runs are collection's episodes and Gymnasium's env.step's."""

import pytest

pytest.importorskip("mujoco", reason="the evaluator needs the mujoco extra")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from mcquad.dau.evaluate import run_policy, table_row  # noqa: E402
from mcquad.envs import env_class  # noqa: E402
from mcquad.errors import InvalidArgument  # noqa: E402
from mcquad.policies.mlp import MLPPolicy  # noqa: E402

TASKS = {"InvertedDoublePendulum": {}, "Swimmer": {}, "Hopper": {}, "HalfCheetah": {},
         "Ant": {"include_cfrc_ext_in_observation": False}, "Pusher": {}}


def _policy(name):
    cls = env_class(f"mcquad/{name}-v0")
    env = cls(**TASKS[name])
    mlp = MLPPolicy.random(env.observation_space.shape[0], env.action_space.shape[0], width=32, seed=3,
                           env_id=f"{name}-v5")
    mlp.env_kwargs = dict(TASKS[name])
    return cls, mlp


@pytest.mark.parametrize("name", list(TASKS))
def test_evaluator_equals_collection_and_env_step(name):
    cls, mlp = _policy(name)
    seeds, steps = [0, 7], 400
    res = run_policy(mlp, seeds, horizon_seconds=steps * 0.001)
    # collection's rewards, summed
    rewards = cls.rollout_batch(seeds, mlp, horizon=steps, **mlp.env_kwargs)
    np.testing.assert_array_equal(res.ret, [r.sum() for r in rewards])
    np.testing.assert_array_equal(res.survived_seconds, [len(r) * 0.001 for r in rewards])
    # Gymnasium's own v5 env, stepped one 1 ms step at a time
    for j, s in enumerate(seeds):
        env = gymnasium.make(f"{name}-v5", frame_skip=1, max_episode_steps=10**6, **mlp.env_kwargs)
        env.unwrapped.model.opt.timestep = 0.001
        o, _ = env.reset(seed=s)
        x0 = env.unwrapped.data.body("torso").xpos[0] if name == "Ant" else env.unwrapped.data.qpos[0]
        ref, term = [], False
        for _ in range(steps):
            o, r, term, _, _ = env.step(mlp(o[None])[0])
            ref.append(r)
            if term:
                break
        x1 = env.unwrapped.data.body("torso").xpos[0] if name == "Ant" else env.unwrapped.data.qpos[0]
        assert len(ref) == len(rewards[j]) and res.terminated[j] == term
        np.testing.assert_allclose(rewards[j], ref, rtol=1e-11 if name == "Ant" else 0, atol=0)
        assert res.forward_velocity[j] == pytest.approx((x1 - x0) / (len(ref) * 0.001), rel=1e-9)
        if name == "Pusher":
            distance = np.linalg.norm(o[17:20] - o[20:23])
            assert res.object_goal_distance[j] == pytest.approx(distance, rel=1e-15)
    row = table_row(name, res)
    assert row["runs"] == 2 and ("within_0.05m" in row) == (name == "Pusher")


def test_unknown_task():
    _, mlp = _policy("Hopper")
    mlp.env_id = "Linear"
    with pytest.raises(InvalidArgument, match="Linear"):
        run_policy(mlp, [0], horizon_seconds=0.01)
