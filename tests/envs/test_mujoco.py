"""MuJoCo envs at dt = 0.001: batched collection against Gymnasium's own env.step."""

import pytest

pytest.importorskip("mujoco", reason="the MuJoCo envs need the mujoco extra")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import mcquad.envs  # noqa: E402, F401  (registers the ids)
from mcquad.envs import check_batched_env, env_class  # noqa: E402
from mcquad.envs.mujoco import AntEnv, HopperEnv, PusherEnv, SwimmerEnv, object_goal_distances  # noqa: E402
from mcquad.errors import InvalidArgument  # noqa: E402

NAMES = ["InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant", "Pusher"]
EXACT = ["InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Pusher"]


def linear_tanh(obs_dim, act_dim, seed=1, scale=0.5, record=None):
    """A fixed random policy tanh(obs W + b).

    The product is an explicit per-row sum, not a BLAS matmul, so that a row's
    action does not depend on the batch it is evaluated in: then batched and
    one-at-a-time runs must agree bit for bit.
    """
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(obs_dim, act_dim)) * scale / np.sqrt(obs_dim)
    b = rng.normal(size=act_dim) * 0.1

    def policy(obs, t=None):
        if record is not None:
            record.append((obs.copy(), None if t is None else np.array(t, copy=True)))
        return np.tanh((obs[:, :, None] * w[None]).sum(axis=1) + b)

    return policy


def gym_reference(name, seed, policy, steps, **kwargs):
    """Rewards, observations and final termination flag of Gymnasium's v5 env stepped one at a time."""
    env = gymnasium.make(f"{name}-v5", frame_skip=1, max_episode_steps=10**6, **kwargs)
    env.unwrapped.model.opt.timestep = 0.001
    obs, _ = env.reset(seed=seed)
    rewards, observations, infos, term = [], [obs], [], False
    for _ in range(steps):
        obs, r, term, _, info = env.step(policy(obs[None])[0])
        rewards.append(r)
        infos.append(info)
        observations.append(obs)
        if term:
            break
    return np.array(rewards), np.array(observations[:-1]), term, infos


def _policy_for(cls, **kwargs):
    env = cls(**kwargs)
    return env.observation_space.shape[0], env.action_space.shape[0]


@pytest.mark.parametrize("name", EXACT)
def test_rewards_observations_terminations_equal_gymnasium(name):
    cls = env_class(f"mcquad/{name}-v0")
    seeds, steps = [0, 5, 11], 300
    record = []
    out = cls.rollout_batch(seeds, linear_tanh(*_policy_for(cls), record=record), horizon=steps)
    # finished rows leave the batch, the others keep their order
    rows = [[i for i in range(len(seeds)) if len(out[i]) > k] for k in range(len(record))]
    batch_obs = [np.array([o[rows[k].index(i)] for k, (o, _) in enumerate(record[:len(out[i])])])
                 for i in range(len(seeds))]
    for i, s in enumerate(seeds):
        ref, ref_obs, term, _ = gym_reference(name, s, linear_tanh(*_policy_for(cls)), steps)
        assert len(out[i]) == len(ref)
        assert term == (len(ref) < steps)
        np.testing.assert_allclose(out[i], ref, rtol=1e-9, atol=0)
        np.testing.assert_array_equal(batch_obs[i], ref_obs)


# Ant's contact forces come from the rebuilt last RK4 stage (module docstring of
# mcquad.envs.mujoco), which rounds at ~1e-15: its rewards agree with env.step to
# 1e-11 relative (measured: 1.5e-13 worst over 36k steps); the others exactly.
RTOL = {"Ant": 1e-11}


@pytest.mark.parametrize("name", NAMES)
def test_batched_env_protocol(name):
    # bit for bit against the Env's own step (Ant: to RTOL), batch invariant, seeds/horizon/progress
    cls = env_class(f"mcquad/{name}-v0")
    check_batched_env(cls, seeds=range(10), horizon=150, rtol=RTOL.get(name, 0.0))


def test_terminations_do_occur_and_compaction_keeps_rows_apart():
    # A Hopper under a random policy falls at different steps from each start:
    # the finished rows are dropped from the batch while the others go on.
    out = check_batched_env(HopperEnv, linear_tanh(*_policy_for(HopperEnv)), seeds=range(6), horizon=600)
    lengths = [len(r) for r in out]
    assert max(lengths) < 600 and len(set(lengths)) > 1


@pytest.mark.parametrize("n", [6, 70])  # one lane, two lanes
def test_progress_adds_up_to_starts_times_horizon(n):
    calls = []
    out = HopperEnv.rollout_batch(np.arange(n), linear_tanh(*_policy_for(HopperEnv)), horizon=600,
                                  on_steps=calls.append)
    assert max(len(r) for r in out) < 600  # every row ended early: their remaining steps count as done
    assert sum(calls) == n * 600 and min(calls) >= 0 and len(calls) > 1


@pytest.mark.parametrize("name", ["Hopper", "Ant"])
def test_two_lanes_equal_small_batches(name):
    # 70 starts run as two pipelined lanes; 10 at a time as one lane each
    cls = env_class(f"mcquad/{name}-v0")
    seeds = np.arange(70)
    policy = linear_tanh(*_policy_for(cls))
    both = cls.rollout_batch(seeds, policy, horizon=400)
    small = [r for i in range(0, 70, 10) for r in cls.rollout_batch(seeds[i:i + 10], policy, horizon=400)]
    assert len(set(len(r) for r in both)) > 1  # rows finish at different steps
    for a, b in zip(both, small, strict=True):
        np.testing.assert_array_equal(a, b)


def test_ant_rewards_equal_gymnasium_in_contact():
    # Contact forces come from the rebuilt last RK4 stage (module docstring);
    # rebuilding rounds at ~1e-15, so the tolerance is 1e-11 relative
    # (measured: 1.5e-13 worst over 36k steps).
    steps = 800
    policy = linear_tanh(*_policy_for(AntEnv), scale=0.3)
    seeds = [0, 2]
    out = AntEnv.rollout_batch(seeds, policy, horizon=steps)
    for s, r in zip(seeds, out):
        ref, _, term, infos = gym_reference("Ant", s, policy, steps, include_cfrc_ext_in_observation=False)
        contact = np.array([info["reward_contact"] for info in infos])
        assert np.count_nonzero(contact) > 50  # the test needs steps in contact
        assert len(r) == len(ref) and term == (len(ref) < steps)
        np.testing.assert_allclose(r, ref, rtol=1e-11, atol=0)


def test_ant_observation_with_contact_forces_equals_gymnasium():
    env = AntEnv(include_cfrc_ext_in_observation=True)
    assert env.observation_space.shape == (105,)
    steps, record = 700, []
    policy = linear_tanh(105, 8, scale=0.3, record=record)
    out = AntEnv.rollout_batch([1], policy, horizon=steps, include_cfrc_ext_in_observation=True)[0]
    ref, ref_obs, _, infos = gym_reference("Ant", 1, linear_tanh(105, 8, scale=0.3), steps,
                                           include_cfrc_ext_in_observation=True)
    assert np.count_nonzero([info["reward_contact"] for info in infos]) > 50
    assert len(out) == len(ref)
    np.testing.assert_allclose(out, ref, rtol=1e-11, atol=0)
    np.testing.assert_allclose(np.concatenate([o for o, _ in record]), ref_obs, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("name", NAMES)
def test_is_a_gymnasium_env_at_fine_dt(name):
    env = gymnasium.make(f"mcquad/{name}-v0")
    u = env.unwrapped
    assert u.dt == pytest.approx(0.001) and u.frame_skip == 1
    assert u.model.opt.timestep == 0.001
    assert type(u).fine_dt() == 0.001
    check_env(u, skip_render_check=True)


@pytest.mark.parametrize("name", ["Hopper", "Ant", "Pusher"])
def test_episode_ends_equal_gymnasium(name):
    # what env.step leaves after each episode's last step: at a fall, or at the horizon
    cls = env_class(f"mcquad/{name}-v0")
    policy = linear_tanh(*_policy_for(cls))
    seeds, steps = [0, 1, 2, 3], 500
    ep = cls.rollout_episodes(seeds, policy, horizon=steps)
    for a, b in zip(ep.rewards, cls.rollout_batch(seeds, policy, horizon=steps), strict=True):
        np.testing.assert_array_equal(a, b)

    def position(d):  # what v5's forward reward differentiates
        return d.body("torso").xpos[0] if name == "Ant" else d.qpos[0]

    for j, s in enumerate(seeds):
        env = gymnasium.make(f"{name}-v5", frame_skip=1, max_episode_steps=10**6, **cls._defaults)
        env.unwrapped.model.opt.timestep = 0.001
        o, _ = env.reset(seed=s)
        assert ep.x_start[j] == position(env.unwrapped.data)
        for _ in range(len(ep.rewards[j])):
            o, _, term, _, _ = env.step(policy(o[None])[0])
        np.testing.assert_allclose(ep.final_obs[j], o, rtol=1e-11 if name == "Ant" else 0, atol=0)
        assert ep.x_end[j] == pytest.approx(position(env.unwrapped.data), rel=1e-12)
        assert ep.terminated[j] == term
    assert ep.terminated.all() if name == "Hopper" else not ep.terminated.any()  # falls / horizons covered


def test_pusher_object_goal_distances():
    policy = linear_tanh(*_policy_for(PusherEnv))
    d = object_goal_distances([0, 4], policy, horizon=200)
    final = PusherEnv.rollout_episodes([0, 4], policy, horizon=200).final_obs
    np.testing.assert_array_equal(d, [np.linalg.norm(o[17:20] - o[20:23]) for o in final])
    # at the start the object is >= 0.17 m from the goal (v5's reset), and 200 ms barely move it
    assert np.all(d > 0.15)
    assert PusherEnv.horizon == 50_000 and PusherEnv().observation_space.shape == (23,)


def test_ant_observation_default_excludes_contact_forces():
    assert AntEnv().observation_space.shape == (27,)
    assert AntEnv(include_cfrc_ext_in_observation=True).observation_space.shape == (105,)


def test_horizon_truncates(monkeypatch):
    env = SwimmerEnv()
    env.horizon = 5
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    assert SwimmerEnv.horizon == 40_000 and HopperEnv.horizon == 50_000
    monkeypatch.setattr(SwimmerEnv, "horizon", 7)
    out = SwimmerEnv.rollout_batch([0, 1], lambda obs, t: np.zeros((len(obs), 2)))
    assert [len(r) for r in out] == [7, 7]


def test_policy_gets_time_in_seconds():
    record = []
    SwimmerEnv.rollout_batch([0, 1], linear_tanh(8, 2, record=record), horizon=4)
    ts = np.array([t for _, t in record])
    np.testing.assert_allclose(ts, np.arange(4)[:, None] * 0.001 * np.ones((1, 2)), rtol=1e-12, atol=1e-15)


def test_bad_arguments():
    with pytest.raises(InvalidArgument, match="frame_skip"):
        HopperEnv(frame_skip=4)
    with pytest.raises(InvalidArgument, match="colour"):
        HopperEnv.fine_dt(colour="red")  # what collect() calls before any work
    with pytest.raises(InvalidArgument, match="colour"):
        HopperEnv.rollout_batch([0], lambda o, t: np.zeros((1, 3)), horizon=3, colour="red")
    with pytest.raises(InvalidArgument, match="expected \\(1, 3\\)"):
        HopperEnv.rollout_batch([0], lambda o, t: np.zeros((1, 2)), horizon=3)


def test_a_failing_lane_stops_both():
    calls = []

    def policy(obs, t):  # fails on its 11th call, in whichever lane that is
        calls.append(len(obs))
        return np.zeros((len(obs), 3 if len(calls) <= 10 else 2))

    with pytest.raises(InvalidArgument, match="expected \\(35, 3\\)"):
        HopperEnv.rollout_batch(np.arange(70), policy, horizon=1000)
    assert calls[:2] == [35, 35] and len(calls) < 20


def test_collect_stores_the_batched_rewards():
    from mcquad.collect import collect

    policy = linear_tanh(*_policy_for(HopperEnv))
    ts = collect("mcquad/Hopper-v0", policy, 3, seed0=10, horizon=50, engine="serial", progress=False)
    assert ts.rewards.dtype == np.float32 and list(ts.seeds) == [10, 11, 12]
    for i, r in enumerate(HopperEnv.rollout_batch([10, 11, 12], policy, horizon=50)):
        np.testing.assert_array_equal(ts[i], r.astype(np.float32))


def _shipped(name):
    from mcquad import policies

    if f"dau/{name}" not in policies.available():
        pytest.skip(f"dau/{name} weights not shipped yet")
    return policies.load(f"dau/{name}")


@pytest.mark.parametrize("name", NAMES)
def test_shipped_dau_policy_is_batch_invariant_and_equals_env_step(name):
    # The MLP's forward is batch invariant (mcquad.policies.mlp), so a start alone, in a
    # batch of 10 and stepped through the Env see identical actions and trajectories.
    cls = env_class(f"mcquad/{name}-v0")
    check_batched_env(cls, _shipped(name), seeds=range(10), horizon=300, rtol=RTOL.get(name, 0.0))


@pytest.mark.parametrize("name", ["HalfCheetah", "Ant"])
def test_growing_n_starts_keeps_earlier_trajectories(name):
    # Ant's contact dynamics turn a last-bit difference in an action into different
    # trajectories within 1,500 steps; so does HalfCheetah's, at a smaller scale.
    from mcquad.collect import collect

    env_id, policy = f"mcquad/{name}-v0", f"dau/{name}"
    _shipped(name)
    kw = dict(horizon=1500, engine="serial", progress=False)
    alone = collect(env_id, policy, 1, seed0=11, **kw)
    small = collect(env_id, policy, 3, seed0=11, **kw)
    large = collect(env_id, policy, 12, seed0=2, chunk_size=5, **kw)
    np.testing.assert_array_equal(small[0], alone[0])
    np.testing.assert_array_equal(large[9], alone[0])
    for i in range(3):
        np.testing.assert_array_equal(large[9 + i], small[i])


def test_a_start_alone_equals_itself_in_either_lane_of_a_large_batch():
    # 66 starts run as two lanes of 33; starts 11 and 40 sit in different lanes, at other
    # positions within the policy's row blocks than alone
    from mcquad.collect import collect

    _shipped("Ant")
    kw = dict(horizon=1500, engine="serial", progress=False)
    batch = collect("mcquad/Ant-v0", "dau/Ant", 66, seed0=0, chunk_size=66, **kw)
    for s in (11, 40):
        np.testing.assert_array_equal(batch[s], collect("mcquad/Ant-v0", "dau/Ant", 1, seed0=s, **kw)[0])
