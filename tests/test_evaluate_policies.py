"""Policies as users have them, against the real things: SB3's evaluate_policy, torch, onnxruntime."""

import gymnasium
import numpy as np
import pytest

from mcquad.errors import InvalidArgument, UserCodeError
from mcquad.evaluate import evaluate
from mcquad.testing.reference import plain_returns

H = 41
EVERY = dict(method="uniform", param=1)  # every step observed: the estimate is each episode's return


def loop_returns(env_id, policy, seeds, **kw):
    """A plain Gymnasium loop: the undiscounted return of each seed's episode."""
    return plain_returns(gymnasium.make(env_id, **kw), policy, seeds)[0]


@pytest.fixture(scope="module")
def ppo():
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", "CartPole-v1", n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu")
    return model.learn(256)


def sb3_returns(model, seeds, env_id="CartPole-v1"):
    """SB3's own evaluate_policy, one episode per seed, deterministic actions."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    out = []
    for s in seeds:
        venv = DummyVecEnv([lambda: Monitor(gymnasium.make(env_id))])
        venv.seed(int(s))  # the next reset is reset(seed=s), as mcquad's trajectory from seed s
        rewards, _ = evaluate_policy(model, venv, n_eval_episodes=1, deterministic=True,
                                     return_episode_rewards=True)
        out.append(rewards[0])
    return np.array(out, np.float64)


def test_sb3_model_object_gives_evaluate_policys_returns(ppo):
    res = evaluate("CartPole-v1", ppo, budget=600, seed=3, **EVERY)
    assert res.n_trajectories >= 3 and res.policy == "stable_baselines3.ppo.ppo:PPO"
    np.testing.assert_array_equal(res.estimates, sb3_returns(ppo, res.seeds))


def test_sb3_file_and_stochastic_actions(ppo, tmp_path, monkeypatch):
    ppo.save(tmp_path / "ppo.zip")
    res = evaluate("CartPole-v1", f"sb3:{tmp_path}/ppo.zip", budget=300, seed=5, **EVERY)
    np.testing.assert_array_equal(res.estimates, sb3_returns(ppo, res.seeds))
    asked = []
    predict = ppo.predict
    monkeypatch.setattr(ppo, "predict", lambda obs, deterministic: asked.append(deterministic)
                        or predict(obs, deterministic=deterministic))
    evaluate("CartPole-v1", ppo, budget=100, seed=5, deterministic=False, **EVERY)
    assert asked and not any(asked)


def test_sb3_model_on_an_env_of_other_shapes_is_one_line(ppo):
    with pytest.raises(InvalidArgument, match=r"takes observations of shape \(4,\), but env 'Pendulum-v1' "
                                              r"has observations of shape \(3,\)"):
        evaluate("Pendulum-v1", ppo, budget=100, seed=0, **EVERY)


def torch_module():
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(3, 16), torch.nn.Tanh(), torch.nn.Linear(16, 1))


def test_torch_module_is_numpy_in_numpy_out():
    torch = pytest.importorskip("torch", reason="the torch extra (train) is not installed")
    m = torch_module()
    res = evaluate("Pendulum-v1", m, budget=4 * H, seed=1, horizon=H, **EVERY)

    def single(obs):
        with torch.no_grad():
            return m(torch.as_tensor(obs[None], dtype=torch.float32)).numpy()[0]

    want = loop_returns("Pendulum-v1", single, res.seeds, max_episode_steps=H)
    np.testing.assert_allclose(res.estimates, want, rtol=1e-5)
    assert res.n_trajectories == 4


@pytest.mark.parametrize("fixed", [True, False])
def test_onnx_with_a_fixed_or_dynamic_batch(tmp_path, fixed):
    torch = pytest.importorskip("torch", reason="exporting the ONNX file needs torch (the train extra)")
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    m = torch_module()
    path = tmp_path / "p.onnx"
    axes = None if fixed else {"obs": {0: "batch"}, "act": {0: "batch"}}
    torch.onnx.export(m, (torch.zeros(1, 3),), str(path), dynamo=False, input_names=["obs"],
                      output_names=["act"], dynamic_axes=axes)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert (session.get_inputs()[0].shape[0] == 1) == fixed

    def single(obs):
        return session.run(None, {"obs": obs[None].astype(np.float32)})[0][0]

    res = evaluate("Pendulum-v1", f"onnx:{path}", budget=5 * H, seed=2, horizon=H, **EVERY)
    want = loop_returns("Pendulum-v1", single, res.seeds, max_episode_steps=H)
    np.testing.assert_allclose(res.estimates, want, rtol=1e-5)
    with pytest.raises(InvalidArgument, match=r"takes observations of shape \(3,\), but env 'CartPole-v1'"):
        evaluate("CartPole-v1", f"onnx:{path}", budget=100, seed=0, **EVERY)


class Noisy:
    """A batched policy whose actions carry noise: equal inputs never give equal outputs."""

    def __init__(self):
        self.rows = []

    def __call__(self, obs, rng):
        self.rows.append(len(obs))
        return np.clip(-8.0 * obs[:, 1:2] - 2.0 * obs[:, 2:3] + 0.1 * rng.standard_normal((len(obs), 1)), -2, 2)


def test_a_noisy_batched_policy_is_called_on_batches_and_its_rng_follows_the_seed():
    p = Noisy()
    a = evaluate("Pendulum-v1", p, budget=8 * H, seed=4, horizon=H, **EVERY)
    assert max(p.rows) == 8  # the 8 trajectories the budget buys, stepped together
    b = evaluate("Pendulum-v1", Noisy(), budget=8 * H, seed=4, horizon=H, **EVERY)
    c = evaluate("Pendulum-v1", Noisy(), budget=8 * H, seed=5, horizon=H, **EVERY)
    np.testing.assert_array_equal(a.estimates, b.estimates)  # same seed, same value
    assert not np.array_equal(a.estimates[1:], c.estimates[:-1])  # same starts, other noise


def test_batched_override():
    rows = []

    def pd(obs, t=None):
        rows.append(np.shape(obs))
        return np.clip(-8.0 * obs[..., 1:2] - 2.0 * obs[..., 2:3], -2.0, 2.0)

    a = evaluate("Pendulum-v1", pd, budget=2 * H, seed=0, horizon=H, batched=False, **EVERY)
    assert set(rows) == {(3,)}  # one observation per call
    rows.clear()
    pd.batched = False
    b = evaluate("Pendulum-v1", pd, budget=2 * H, seed=0, horizon=H, batched=True, **EVERY)
    assert all(len(r) == 2 for r in rows)  # the argument wins over the attribute
    np.testing.assert_allclose(a.estimates, b.estimates, rtol=1e-6)


def test_a_policy_or_reward_that_raises_is_one_line():
    def broken(obs):
        raise KeyError("no such joint")

    with pytest.raises(InvalidArgument, match=r"policy '.*broken' raised KeyError on observations of shape "
                                              r"\(3,\) from env 'Pendulum-v1': 'no such joint'"):
        evaluate("Pendulum-v1", broken, budget=100, seed=0, horizon=H, **EVERY)

    def reward(obs, action, next_obs):
        return 1 / 0

    with pytest.raises(UserCodeError, match=r"reward function '.*reward' raised ZeroDivisionError"):
        evaluate("Pendulum-v1", lambda obs: np.zeros((len(obs), 1)), budget=100, seed=0, horizon=H,
                 reward=reward, **EVERY)


def test_cli_sb3_stochastic_and_mismatch(ppo, tmp_path, capsys):
    from mcquad.cli import main

    ppo.save(tmp_path / "ppo.zip")
    assert main(["evaluate", "Pendulum-v1", "--policy", f"sb3:{tmp_path}/ppo.zip", "--budget", "100",
                 "--method", "uniform", "--param", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "(4,)" in err and "(3,)" in err
    assert main(["evaluate", "CartPole-v1", "--policy", f"sb3:{tmp_path}/ppo.zip", "--budget", "100",
                 "--method", "uniform", "--param", "1", "--stochastic", "--seed", "0"]) == 0
