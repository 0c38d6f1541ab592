"""LinearQuadratic-v0: the Env, its batched simulator, and its exact value."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import quad, solve_ivp

import mcquad  # noqa: F401  (registers mcquad/ ids)
from mcquad import quadrature as q
from mcquad.collect import collect
from mcquad.envs import check_batched_env
from mcquad.envs.linear import DEFAULTS
from mcquad.envs.linear import LinearQuadraticEnv as LQ
from mcquad.errors import InvalidArgument
from mcquad.policies import load

ID = "mcquad/LinearQuadratic-v0"


def test_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded observation space: a warning, not a failure
        check_env(gymnasium.make(ID, T=0.05).unwrapped, skip_render_check=True)


def _wiggle(obs, t):  # a non-zero, state- and time-dependent offset
    return np.clip(np.sin(7 * t)[:, None] * 0.5 + 0.1 * obs, -1, 1).astype(np.float32)


@pytest.mark.parametrize("policy", [load("linear/zero"), _wiggle, None])
@pytest.mark.parametrize("horizon", [None, 12])
def test_batched_env_protocol(policy, horizon):
    # bit for bit against Env.step (whose info["t"] the policy gets), batch invariant, seeds/horizon handled
    kw = dict(T=0.3, dt=0.01, sigma=0.7, a=0.3)
    batch = check_batched_env(LQ, policy, seeds=[0, 5, 9, 2], horizon=horizon, **kw)
    assert [len(r) for r in batch] == [horizon or 31] * 4
    assert not np.array_equal(batch[0], batch[1])  # the seed matters


def test_offset_changes_rewards():
    kw = dict(T=0.3, dt=0.01)
    assert not np.array_equal(LQ.rollout_batch([0], _wiggle, **kw)[0],
                              LQ.rollout_batch([0], load("linear/zero"), **kw)[0])


def test_horizon_and_dt():
    assert len(LQ.rollout_batch([0], load("linear/zero"), horizon=7, T=1.0, dt=0.1)[0]) == 7
    ts = collect(ID, "linear/zero", 4, env_kwargs=dict(T=0.5, dt=0.01), progress=False)
    assert ts.dt == 0.01 and np.all(ts.lengths == 51)


@pytest.mark.parametrize("kw", [dict(x=1), dict(dt=0), dict(T=1.0, dt=0.3), dict(sigma=-1),
                                dict(q=float("nan"))])
def test_bad_kwargs(kw):
    with pytest.raises(InvalidArgument):
        LQ.fine_dt(**kw)


def _reference_value(gamma, tau, a, b, sigma, k, q, r, x0_mean, x0_std, **_):
    """Numerical: solve dP/dt = 2 α P + σ² and integrate −c γ^t P(t) with scipy."""
    alpha, c = a - b * k, q + r * k * k
    sol = solve_ivp(lambda t, P: 2 * alpha * P + sigma ** 2, (0, tau), [x0_mean ** 2 + x0_std ** 2],
                    dense_output=True, rtol=1e-11, atol=1e-13)
    val, _ = quad(lambda t: -c * gamma ** t * sol.sol(t)[0], 0, tau, epsabs=1e-12, epsrel=1e-11)
    return val


@pytest.mark.parametrize("over", [{}, dict(a=2.0, k=2.0), dict(a=1.0, k=0.5), dict(a=2.0 + 1e-12, k=2.0),
                                  dict(sigma=0.0, x0_std=0.0)])
@pytest.mark.parametrize("gamma", [1.0, 0.7])
def test_true_value_closed_form_vs_ode(over, gamma):
    p = {**DEFAULTS, **over}
    exact = LQ.true_value_of(gamma=gamma, **p)
    # the ODE tolerances above leave ~1e-9 relative
    assert exact == pytest.approx(_reference_value(gamma, p["T"], **p), rel=1e-8)
    env = gymnasium.make(ID, **p).unwrapped
    assert env.true_value(gamma) == exact


def test_true_value_with_horizon_truncates_time():
    p = dict(T=2.0, dt=0.01)
    assert LQ.true_value_of(horizon=101, **p) == pytest.approx(LQ.true_value_of(T=1.0, dt=0.01))


def test_true_value_vs_monte_carlo():
    # 20,000 starts at dt = 1e-3: the Monte-Carlo standard error is ~0.7% of |v|; the
    # Euler–Maruyama bias (fine_grid_value_of − true_value_of) is ~0.02%.
    kw = dict(T=1.0, dt=1e-3)
    ts = collect(ID, "linear/zero", 20_000, env_kwargs=kw, progress=False)
    g = q.full_many(ts, dt=ts.dt)
    se = g.std(ddof=1) / math.sqrt(len(g))
    v = LQ.true_value_of(**kw)
    assert abs(g.mean() - v) < 4 * se
    fine = LQ.fine_grid_value_of(**kw)
    assert abs(fine - v) < 1e-3 * abs(v) and abs(g.mean() - fine) < 4 * se
    # the discrete chain's expectation is exactly what a coarse dt converges to
    coarse = dict(T=1.0, dt=0.1)
    gc = q.full_many(collect(ID, "linear/zero", 20_000, env_kwargs=coarse, progress=False), dt=0.1)
    sec = gc.std(ddof=1) / math.sqrt(len(gc))
    assert abs(gc.mean() - LQ.fine_grid_value_of(**coarse)) < 4 * sec


def test_fine_grid_value_is_the_chains_expectation():
    # without noise the chain is deterministic, so its trapezoid return is its expectation
    kw = dict(T=1.0, dt=0.1, sigma=0.0, x0_std=0.0, a=0.5)
    r = LQ.rollout_batch([0], load("linear/zero"), **kw)[0]
    assert q.full(r, dt=0.1, gamma=0.8) == pytest.approx(LQ.fine_grid_value_of(gamma=0.8, **kw), rel=1e-13)
    assert abs(LQ.fine_grid_value_of(**kw) - LQ.true_value_of(**kw)) > 1e-3  # a coarse grid's own bias
