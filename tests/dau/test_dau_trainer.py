"""DAU trainer (torch): losses, exploration, training, checkpoints and resumption, NumPy export."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mcquad.dau import trainer as T  # noqa: E402
from mcquad.errors import DataError  # noqa: E402
from mcquad.policies.mlp import load_npz  # noqa: E402


def tiny(dt, gamma=0.7):
    torch.manual_seed(0)
    return T.DAU(3, 2, dt, gamma, hidden=8, layers=2)


def test_advantage_is_exactly_zero_at_policy_action():
    ag = tiny(0.01)
    s = torch.randn(64, 3)
    assert torch.equal(ag.advantage(s, ag.actor(s).detach()), torch.zeros(64))
    assert not torch.equal(ag.advantage(s, torch.rand(64, 2) * 2 - 1), torch.zeros(64))
    # hence Q(s, pi(s)) = V(s) at every dt
    assert torch.equal(ag.q(s, ag.actor(s).detach()), ag.v(s)[:, 0])


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.05])
def test_q_and_target_scale_with_dt(dt):
    ag = tiny(dt, gamma=0.7)
    s, s2, a = torch.randn(16, 3), torch.randn(16, 3), torch.rand(16, 2) * 2 - 1
    r, done = torch.randn(16), (torch.arange(16) % 2).float()
    v2 = ag.v_target(s2)[:, 0]
    want = r * dt + 0.7**dt * (1 - done) * v2
    assert torch.allclose(ag.target(r, done, s2), want, atol=1e-6)
    assert torch.allclose(ag.target(r, torch.ones(16), s2), r * dt)  # terminal: no bootstrap
    want_q = ag.v(s)[:, 0] + dt * ag.advantage(s, a)
    assert torch.allclose(ag.q(s, a), want_q)
    loss = ag.critic_loss(s, a, r, done, s2)
    assert torch.allclose(loss, (((want_q - want) / dt) ** 2).mean(), rtol=1e-5)


def test_learning_rates_scale_with_dt():
    for dt in (0.002, 0.02):
        opt_a, opt_c = tiny(dt).optimizers(lr=0.5)
        for opt in (opt_a, opt_c):
            g = opt.param_groups[0]
            assert isinstance(opt, torch.optim.RMSprop)
            assert g["lr"] == pytest.approx(0.5 * dt) and g["alpha"] == pytest.approx(1 - dt)


def test_ou_noise_is_coherent_in_physical_time(tmp_path):
    # X <- X (1 - theta dt) + sigma sqrt(dt) N: stationary std sigma sqrt(dt / (1 - (1 - theta dt)^2)),
    # which tends to sigma / sqrt(2 theta) as dt -> 0, and correlation exp(-theta) after one second
    for dt in (0.002, 0.05):
        tr = T.Trainer(T.Config(env="Linear", dt=dt, n_envs=4000, steps=10), tmp_path / str(dt), quiet=True)
        for _ in range(round(1.0 / dt)):
            tr._explore(tr.envs.obs)
        x0 = tr.noise.copy()
        assert x0.std() == pytest.approx(1.5 * np.sqrt(dt / (1 - (1 - 7.5 * dt) ** 2)), rel=0.05)
        for _ in range(round(0.2 / dt)):
            tr._explore(tr.envs.obs)
        corr = np.corrcoef(x0[:, 0], tr.noise[:, 0])[0, 1]
        assert corr == pytest.approx((1 - 7.5 * dt) ** round(0.2 / dt), abs=0.06)
    assert (1 - 7.5 * 0.002) ** 100 == pytest.approx(np.exp(-1.5), rel=0.02)


def linear_cfg(**kw):
    base = dict(env="Linear", steps=4000, n_envs=8, warmup=400, batch=64, utd=0.5, log_every=800,
                eval_every=800, ckpt_every=2000, eval_episodes=16, buffer_size=10_000)
    base.update(kw)
    return T.Config(**base)


def test_short_training_improves_the_return(tmp_path):
    tr = T.Trainer(linear_cfg(), tmp_path / "run", quiet=True)
    before = tr.eval_episodes()[0]
    tr.run()
    after = tr.eval_episodes()[0]
    # return per second of the single integrator x' = u: u = 0 scores -E[x0^2] = -1/3, pushing
    # the wrong way below -1 (the untrained actor, here), pushing x to 0 about -0.05
    assert before < -1 and after > -0.2, (before, after)
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert len(rows) == 5 and set(T.CSV_FIELDS) <= set(rows[0])
    assert (tmp_path / "run" / "curves.png").stat().st_size > 1000


def test_export_round_trip_and_load_without_torch(tmp_path):
    out = tmp_path / "run"
    T.train(T.Config(env="InvertedDoublePendulum", steps=200, n_envs=2, warmup=50, batch=16,
                     hidden=16, eval_every=10**6, ckpt_every=10**6, log_every=10**6), out, quiet=True)
    npz = T.export_npz(out / "last.pt", "dau/Test", tmp_path / "Test.npz")
    pol = load_npz(npz)
    assert (pol.name, pol.env_id, pol.obs_dim, pol.act_dim) == ("dau/Test", "InvertedDoublePendulum-v5", 9, 1)
    tr = T.Trainer(T.Config(env="InvertedDoublePendulum", steps=400, n_envs=2), out, resume=True, quiet=True)
    obs = np.random.default_rng(1).normal(size=(500, 9)) * tr.norm.std * 3 + tr.norm.mean
    with torch.no_grad():
        u = tr.agent.actor(torch.as_tensor(tr.norm(obs), dtype=torch.float32)).numpy()
    want = tr.envs.low + (u + 1) / 2 * (tr.envs.high - tr.envs.low)
    np.testing.assert_allclose(pol(obs), want, atol=1e-5)
    code = ("import sys, mcquad.policies as P, mcquad.policies.mlp as M; "
            "n = 'dau/InvertedDoublePendulum'; P.load(n) if n in P.available() else None; "
            f"p = M.load_npz({str(npz)!r}); p(p.mean[None]); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("env", ["Linear", "InvertedDoublePendulum"])
def test_resume_matches_uninterrupted_run(tmp_path, env):
    kw = dict(env=env, n_envs=2, warmup=60, batch=16, hidden=16, utd=0.5, log_every=100,
              eval_every=150, eval_episodes=2, ckpt_every=200, buffer_size=5000)
    full = T.train(T.Config(steps=400, **kw), tmp_path / "a", quiet=True)
    T.train(T.Config(steps=200, **kw), tmp_path / "b", quiet=True)
    part = T.train(T.Config(steps=400, **kw), tmp_path / "b", resume=True, quiet=True)
    for k, v in full.agent.state_dict().items():
        assert torch.equal(v, part.agent.state_dict()[k]), k
    np.testing.assert_array_equal(full.envs.obs, part.envs.obs)

    def strip(p):
        return [{k: r[k] for k in r if "per_s" not in k and k != "wall_seconds"}
                for r in csv.DictReader(open(p))]

    assert strip(tmp_path / "a" / "log.csv") == strip(tmp_path / "b" / "log.csv")
    with pytest.raises(ValueError, match="out"):
        T.Trainer(T.Config(steps=400, **kw), tmp_path / "a")


def test_cli_train_and_export(tmp_path):
    from mcquad.cli import main

    out = tmp_path / "cli"
    assert main(["train-dau", "Linear", "--steps", "120", "--n-envs", "4", "--warmup", "40",
                 "--batch", "16", "--out", str(out), "--quiet"]) == 0
    assert main(["train-dau", "Linear", "--steps", "120", "--out", str(out), "--quiet"]) == 2
    assert main(["train-dau", "Nope", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert main(["export-policy", str(out / "last.pt"), "--name", "dau/Linear",
                 "--out", str(tmp_path / "L.npz")]) == 0
    assert load_npz(tmp_path / "L.npz").act_dim == 1
    assert main(["export-policy", str(out / "last.pt"), "--name", "Linear"]) == 2


def test_resume_from_committed_checkpoint_refills_replay(tmp_path):
    """A committed best.pt alone (no last.pt, no replay.pt) continues training: weights, optimiser
    and normalisation carry over, and updates wait until the buffer holds ``warmup`` fresh
    transitions collected by the policy itself."""
    kw = dict(env="Linear", n_envs=2, warmup=60, batch=16, hidden=16, utd=0.5, log_every=100,
              eval_every=100, eval_episodes=2, ckpt_every=200, buffer_size=5000)
    T.train(T.Config(steps=300, **kw), tmp_path / "run", quiet=True)
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "best.pt").write_bytes((tmp_path / "run" / "best.pt").read_bytes())
    ck = torch.load(shipped / "best.pt", weights_only=True)
    tr = T.Trainer(T.Config(steps=ck["t"] + 200, **kw), shipped, resume=True, quiet=True)
    assert (tr.t, tr.updates, tr.buffer.n, tr.fill) == (ck["t"], ck["updates"], 0, 60)
    for k, v in ck["agent"].items():
        assert torch.equal(v, tr.agent.state_dict()[k]), k
    tr.run()
    assert tr.t == ck["t"] + 200 and tr.buffer.n == 200
    # none while refilling; from the step that brings the buffer to 60 (2 envs), 0.5 per transition
    assert tr.updates == ck["updates"] + int(ck["credit"] + (200 - 60 + 2) * 0.5)
    assert (shipped / "last.pt").is_file() and (shipped / "replay.pt").is_file()
    with pytest.raises(DataError, match="no checkpoint"):
        T.Trainer(T.Config(steps=10, **kw), tmp_path / "empty", resume=True)


def test_replay_holds_real_transitions_and_truncation_is_not_terminal(tmp_path):
    # the single integrator's s' is s + clip(a) dt for every stored transition, also the last
    # of each episode (a reset observation there would break it); it only truncates, so d = 0
    tr = T.train(linear_cfg(steps=500, n_envs=2, warmup=500, log_every=10**6, eval_every=10**6),
                 tmp_path / "run", quiet=True)
    b = tr.buffer
    assert b.n == 500 and tr.envs.max_steps == 100 and len(tr.done_returns) == 4
    np.testing.assert_allclose(b.s2, b.s + np.clip(b.a, -1, 1) * 0.05, atol=1e-6)
    assert not b.d.any()


def test_resume_restarts_envs_it_cannot_restore(tmp_path, capsys):
    """A checkpoint whose env state does not fit (here: another simulator state size) resumes
    with every env reset from restart_seed(seed, t) + i and its episode and noise at zero."""
    from mcquad.dau.envs import make_batch

    kw = dict(n_envs=2, warmup=60, batch=16, hidden=16, log_every=100, eval_every=10**6,
              ckpt_every=200, eval_episodes=2)
    T.train(linear_cfg(steps=200, seed=3, **kw), tmp_path / "run", quiet=True)
    ck = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    state = T._unjson(json.loads(ck["envs"]))
    state["physics"] = [np.zeros(5) for _ in state["physics"]]
    ck["envs"] = json.dumps(T._jsonable(state))
    torch.save(ck, tmp_path / "run" / "last.pt")
    tr = T.Trainer(linear_cfg(steps=300, **kw), tmp_path / "run", resume=True)
    seed = T.restart_seed(3, 200)
    assert f"new episodes from seed {seed}" in capsys.readouterr().err
    np.testing.assert_array_equal(tr.envs.obs, make_batch("Linear", 2, seed).obs)
    assert not tr.noise.any() and not tr.ep_len.any() and tr.t == 200
    assert seed != T.restart_seed(3, 400) and seed != T.restart_seed(4, 200)
    tr.run()
    assert tr.t == 300


@pytest.mark.parametrize("env", ["InvertedDoublePendulum", "Hopper"])
def test_committed_checkpoint_resumes_with_its_env_state(tmp_path, env):
    """checkpoints/dau/<Env>/best.pt, written by the batch these envs replaced, resumes with the
    envs in the state it saved."""
    from pathlib import Path

    src = Path(__file__).parents[2] / "checkpoints" / "dau" / env / "best.pt"
    (tmp_path / "best.pt").write_bytes(src.read_bytes())
    ck = torch.load(src, weights_only=True)
    saved = T._unjson(json.loads(ck["envs"]))
    tr = T.Trainer(T.Config(steps=ck["t"] + 80), tmp_path, resume=True, quiet=True)
    np.testing.assert_array_equal(tr.envs.obs, saved["obs"])
    np.testing.assert_array_equal(tr.envs.get_state()["physics"], saved["physics"])
    assert [e.get_wrapper_attr("_elapsed_steps") for e in tr.envs.envs] == saved["elapsed"]
    tr.run()
    assert tr.t == ck["t"] + 80 and tr.buffer.n == 80 and tr.updates == ck["updates"]


def test_pusher_trains_exports_and_loads_by_name(tmp_path, monkeypatch):
    """train-dau Pusher: Gymnasium's Pusher-v5 at model timestep 0.001 s, 20 steps held (0.02 s),
    10 s episodes; its export loads as dau/Pusher once the weights are there, and only then."""
    import mcquad.policies as P
    from mcquad.cli import main

    out = tmp_path / "run"
    assert main(["train-dau", "Pusher", "--steps", "120", "--n-envs", "2", "--warmup", "40",
                 "--batch", "16", "--hidden", "16", "--out", str(out), "--quiet"]) == 0
    tr = T.Trainer(T.Config(steps=120), out, resume=True, quiet=True)
    u = tr.envs.envs[0].unwrapped
    assert (u.spec.id, u.model.opt.timestep, u.frame_skip, tr.dt, tr.envs.max_steps) == (
        "Pusher-v5", 0.001, 20, 0.02, 500)
    assert (tr.cfg.gamma, tr.cfg.lr) == (0.8, 0.015)
    monkeypatch.setattr(P, "WEIGHTS_DIR", tmp_path / "weights")
    assert "dau/Pusher" not in P.available()
    assert main(["export-policy", str(out / "last.pt"), "--name", "dau/Pusher"]) == 0
    assert "dau/Pusher" in P.available()
    pol = P.load("dau/Pusher")
    assert (pol.env_id, pol.obs_dim, pol.act_dim, pol.meta["train_dt"]) == ("Pusher-v5", 23, 7, 0.02)
    a = pol(tr.envs.obs)
    assert a.shape == (2, 7) and np.all(np.abs(a) <= 2)


def test_evaluation_runs_the_tasks_eval_horizon_and_best_is_ranked_over_it(tmp_path, monkeypatch):
    """A task's ``eval_seconds`` sets the evaluation episodes' length (training episodes keep theirs),
    and ``best.pt`` records that horizon, so a checkpoint ranked over another is ranked again."""
    import dataclasses

    from mcquad.dau import envs as E

    cfg = linear_cfg(steps=1600, warmup=400, eval_every=800, ckpt_every=800)
    tr = T.train(cfg, tmp_path / "a", quiet=True)  # ranked over 5 s, one episode
    assert tr.eval_episodes()[1] == pytest.approx(5.0) and tr._best_metric() == "horizon_rate/5s"
    assert np.isfinite(tr.best)
    monkeypatch.setitem(E.TASKS, "Linear", dataclasses.replace(E.TASKS["Linear"], eval_seconds=2.0))
    tr = T.Trainer(linear_cfg(steps=10), tmp_path / "b", quiet=True)
    assert tr.envs.max_steps == 100  # 5 s of 0.05 s: the training episodes are unchanged
    assert tr.eval_episodes()[1] == pytest.approx(2.0) and tr._best_metric() == "horizon_rate/2s"
    resumed = T.Trainer(T.Config(steps=2000), tmp_path / "a", resume=True, quiet=True)  # its own settings
    assert resumed.best == -np.inf  # ranked over 5 s before: ranked again over 2 s from here
    assert E.task("Pusher").eval_horizon == 50.0 and E.task("Pusher").max_episode_seconds == 10.0


def test_every_evaluation_keeps_a_snapshot_and_resume_may_change_the_discount(tmp_path, capsys):
    out = tmp_path / "run"
    T.train(linear_cfg(steps=1600), out, quiet=True)
    snaps = sorted(p.name for p in (out / "snapshots").iterdir())
    assert snaps == ["000000800.pt", "000001600.pt"]
    snap = torch.load(out / "snapshots" / snaps[0], weights_only=True)
    assert snap["t"] == 800 and "replay" not in snap
    tr = T.Trainer(T.Config(env="Linear", steps=2400, gamma=0.9), out, resume=True)
    assert (tr.cfg.gamma, tr.agent.gamma, tr.cfg.batch) == (0.9, 0.9, 64)  # the run's own batch
    assert "discount 0.5 -> 0.9 per second" in capsys.readouterr().out
    same = T.Trainer(T.Config(env="Linear", steps=2400), out, resume=True, quiet=True)
    assert same.cfg.gamma == 0.5  # no --gamma: the saved one
