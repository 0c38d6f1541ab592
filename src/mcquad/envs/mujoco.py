"""MuJoCo environments at the fine time step dt = 0.001 s.

Each class is the Gymnasium v5 environment with ``frame_skip=1`` and the model
timestep set to 0.001 s, truncated after ``horizon`` fine steps (50,000;
Swimmer 40,000).  Keyword arguments are those of the v5 env (``frame_skip`` is
fixed to 1).  ``AntEnv`` defaults to ``include_cfrc_ext_in_observation=False``:
the shipped DAU policy for Ant is trained without contact forces in its
observation.

Fast collection (:meth:`rollout_batch`) steps many simulations at once on a
``mujoco.batch.Batch`` thread pool (one state row per start, ``nthread`` = the
usable cores) and evaluates the policy on the whole batch at every fine step.
``Batch`` is MuJoCo's closed-loop sibling of ``mujoco.rollout``: like it, it
loads a state row into a per-thread ``MjData``, steps and saves the row back,
but its rows are the full ``mjSTATE_INTEGRATION`` state (including
``qacc_warmstart``, which ``mujoco.rollout`` takes but does not return, so it
would restart every fine step from zero) and it copies out the derived fields
the v5 envs read after ``mj_step`` (``site_xpos``, ``qfrc_constraint``,
``xpos``: for RK4 models these belong to the last Runge-Kutta stage, not to any
state, so they cannot be rebuilt from states).  Hence the trajectories are
bit-identical to Gymnasium's ``env.step`` loop and rewards, observations and
terminations follow from the v5 formulas, vectorised in NumPy over the batch:
each class's ``_obs`` and ``_reward`` are the one definition of its task, used
by collection (:meth:`rollout_batch`), by the DAU evaluator and the benchmarks
(:meth:`rollout_episodes`, which also returns how each episode ends).
Finished rows are dropped from the calls (no physics is spent on them) and only
rewards are kept.  Batches of 64 or
more run as two lanes, each stepped by its own thread with half the simulation
threads: while one lane steps (``Batch.step`` releases the GIL) the policy
runs on the other, so the policy's time overlaps the physics.  The policy is
never called from two threads at once.

Ant's contact cost needs ``cfrc_ext``, which Gymnasium computes by
``mj_rnePostConstraint`` on the ``MjData`` left by ``mj_step``, i.e. from the
contacts of the last RK4 stage, at the state ``x_t + h*k3`` that no batch API
returns.  Rows without contacts (``ncon = 0`` in that stage) have
``cfrc_ext = 0`` exactly.  For rows in contact we rebuild that stage's
``(qpos, qvel)`` from its kinematics (``xpos``, ``xquat``, ``cvel``, ``cdof``,
which the batch does return), run one ``mj_forward`` there on the batch
(an accelerometer added to the model makes MuJoCo compute ``cfrc_ext``; sensors
do not feed back into the physics), then restore the rows.  Measured against
Gymnasium over 36k Ant steps (8k in contact): per-step rewards within 1.2e-14
absolute, 1.5e-13 relative; tested at 1e-11 relative.  The cost is one extra
``mj_forward`` per step in contact (an RK4 step is four).  The same
``cfrc_ext`` feeds the observation when ``include_cfrc_ext_in_observation=True``.
"""

from __future__ import annotations

import contextlib
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import AntEnv as _AntV5
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv as _HalfCheetahV5
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv as _HopperV5
from gymnasium.envs.mujoco.inverted_double_pendulum_v5 import InvertedDoublePendulumEnv as _IDPV5
from gymnasium.envs.mujoco.pusher_v5 import PusherEnv as _PusherV5
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv as _SwimmerV5

from ..engines import default_jobs
from ..errors import InvalidArgument
from .protocol import BatchedEnvBase, StepCounter, check_seeds

FINE_DT = 0.001
_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)


def _one_blas_thread():
    """Limit BLAS to one thread while the policy runs between simulation calls.

    Idle OpenBLAS threads spin and take the cores from the simulation threads:
    on 2 cores a 2x256 MLP then runs several times slower than on one thread.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it BLAS keeps its own threads
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


_MIN_LANE = 32  # fewest simulations worth a lane of their own


@dataclass
class Episodes:
    """Batched episodes, one entry per seed (S of them).

    rewards : S 1-D float64 arrays, the reward of each fine step (as ``rollout_batch``).
    final_obs : (S, obs_dim) the observation ``env.step`` returned after each episode's last step.
    terminated : (S,) bool, the episode ended by termination (not at the horizon).
    x_start, x_end : (S,) the forward position (m) v5's forward reward differentiates
        (``qpos[0]``; Ant: the torso's x) at the start and after the last step.
    """

    rewards: list
    final_obs: np.ndarray
    terminated: np.ndarray
    x_start: np.ndarray
    x_end: np.ndarray


class _Lane:
    """A batch of simulations stepped together: obs -> policy -> ctrl, step, rewards."""

    def __init__(self, cls, env, model, seeds, horizon, nthread):
        self.cls, self.env = cls, env
        n = len(seeds)
        self.batch = batch = mujoco.batch.Batch(model, nsim=n, nthread=nthread)
        for i, s in enumerate(seeds):
            env.reset(seed=int(s))
            mujoco.mj_getState(env.model, env.data, batch.state[i], _STATE)
        # Bound before the forward: a derived field bound later reads zero until the next call.
        self.f = {name: batch.bind(name) for name in cls._bind}
        self.time, self.ctrl = batch.bind("time"), batch.bind("ctrl")
        batch.forward()  # derived fields at the start state, as reset's mj_forward
        self.ctx = cls._start(env, batch, self.f)
        self.x_start = np.array(cls._position(self.f, self.ctx), dtype=np.float64)
        self.rewards = np.empty((n, horizon))  # pages of unused steps are never touched
        self.lengths = np.full(n, horizon, dtype=np.int64)
        self.act_dim = env.action_space.shape[0]
        # each row's end: its last observation, forward position and whether it terminated
        self.final = np.full((n, env.observation_space.shape[0]), np.nan)
        self.x_end = np.full(n, np.nan)
        self.terminated = np.zeros(n, dtype=bool)
        self.active = np.arange(n)
        self.ids = None  # None = every simulation, cheaper than an index array

    @property
    def alive(self) -> bool:
        return len(self.active) > 0

    def _view(self):
        return {name: a if self.ids is None else a[self.ids] for name, a in self.f.items()}

    def act(self, policy):
        cls, ids, n = self.cls, self.ids, len(self.active)
        view = self._view()
        obs = cls._obs(self.env, view, self.ctx, ids)
        act = np.asarray(policy(obs, self.time.copy() if ids is None else self.time[ids]), dtype=np.float64)
        if act.size != n * self.act_dim:
            raise InvalidArgument(f"policy returned actions of shape {act.shape} for {n} "
                                  f"observations; expected ({n}, {self.act_dim})")
        self.last_act = act.reshape(n, self.act_dim)
        if ids is None:
            self.ctrl[:] = self.last_act
        else:
            self.ctrl[ids] = self.last_act
        self.before = cls._before(self.env, view, self.ctx, ids)

    def step(self):
        self.batch.step(self.ids)

    def finish(self, k) -> bool:
        """Record the rewards of fine step k, drop finished rows; False once none is left."""
        r, term = self.cls._reward(self.env, self._view(), self.last_act, self.before, self.ctx, self.batch,
                                   self.ids, self.active)
        self.rewards[self.active, k] = r
        if term.any():
            self._record_end(term)
            self.terminated[self.active[term]] = True
            self.lengths[self.active[term]] = k + 1
            self.active = self.active[~term]
            self.cls._drop(self.ctx, ~term)
            self.ids = self.active
        return self.alive

    def run(self, policy, horizon, lock, on_steps, failed, every=250):
        """Step until every row is finished or ``failed`` (an Event) is set; report
        progress every ``every`` fine steps; set ``failed`` on an error."""
        def report(k):
            with lock:
                on_steps(k)

        counter = StepCounter(report, len(self.lengths), every)
        try:
            for k in range(horizon):
                with lock:
                    self.act(policy)
                self.step()
                if not self.finish(k) or failed.is_set():
                    break
                counter.tick(k)
        except BaseException:
            failed.set()  # stops the other lane too
            raise
        if self.alive:
            self._record_end(np.ones(len(self.active), dtype=bool))
        counter.close(len(self.lengths) * horizon)

    def _record_end(self, rows):
        """Keep the observation and forward position of the active rows ``rows`` (a mask)."""
        view = self._view()
        self.final[self.active[rows]] = self.cls._obs(self.env, view, self.ctx, self.ids)[rows]
        self.x_end[self.active[rows]] = self.cls._position(view, self.ctx)[rows]

    def result(self):
        return [self.rewards[i, :self.lengths[i]] for i in range(len(self.lengths))]


class _FineMujoco(BatchedEnvBase):
    """Mixin turning a Gymnasium v5 MuJoCo env into its dt = 0.001 version."""

    horizon = 50_000
    default_engine = "serial"  # the batch's threads already use every core
    default_chunk_size = 500
    reward_dtype = np.float32
    _defaults: dict = {}
    _bind = ("qpos", "qvel")  # MjData fields the obs/reward need

    def __init__(self, **kwargs):
        if kwargs.get("frame_skip", 1) != 1:
            raise InvalidArgument(f"frame_skip is fixed to 1 in {type(self).__name__}, "
                                  f"got {kwargs['frame_skip']!r}")
        kwargs.pop("frame_skip", None)
        kwargs = {**self._defaults, **kwargs}
        try:
            super().__init__(frame_skip=1, **kwargs)
        except (TypeError, OSError) as e:  # an unknown kwarg, a missing model file
            raise InvalidArgument(f"bad env arguments for {type(self).__name__}: {e}") from None
        utils.EzPickle.__init__(self, **kwargs)
        self.model.opt.timestep = FINE_DT
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self._elapsed = 0

    def reset(self, *, seed=None, options=None):
        self._elapsed = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self._elapsed += 1
        return obs, reward, terminated, truncated or self._elapsed >= self.horizon, info

    # -- batched simulator ------------------------------------------------------------
    @classmethod
    def fine_dt(cls, **env_kwargs) -> float:
        """Seconds per fine step (0.001); InvalidArgument for kwargs the v5 env does not take."""
        if env_kwargs:
            cls(**env_kwargs)
        return FINE_DT

    @classmethod
    def rollout_batch(cls, seeds, policy, *, horizon: int | None = None, nthread: int | None = None,
                      on_steps=None, **env_kwargs) -> list[np.ndarray]:
        """Per-fine-step rewards of ``policy`` from each start ``env.reset(seed=s)``.

        BLAS is limited to one thread meanwhile (threadpoolctl), since its idle
        threads would compete with the simulation threads; a torch policy
        should likewise run with ``torch.set_num_threads(1)``.

        Parameters
        ----------
        seeds : (S,) ints, reset seeds.
        policy : ``policy(obs (n, obs_dim), t (n,) seconds) -> (n, act_dim)`` actions,
            called once per fine step on every unfinished row.
        horizon : fine steps per trajectory (default ``cls.horizon``).
        nthread : simulation threads (default: the usable cores).
        on_steps : optional ``on_steps(k)`` progress callback: ``k`` more
            (start, fine step) pairs are done (a trajectory that ends early
            counts its remaining steps as done), so the calls add up to
            ``S * horizon``.
        env_kwargs : keyword arguments of the env (those of the v5 env).

        Returns
        -------
        list of S float64 arrays, reward of each fine step; a trajectory ends at
        (and includes) its terminating step, else after ``horizon`` steps.
        """
        return cls.rollout_episodes(seeds, policy, horizon=horizon, nthread=nthread, on_steps=on_steps,
                                    **env_kwargs).rewards

    @classmethod
    def rollout_episodes(cls, seeds, policy, *, horizon: int | None = None, nthread: int | None = None,
                         on_steps=None, **env_kwargs) -> Episodes:
        """:meth:`rollout_batch`'s episodes with what each ends in (:class:`Episodes`)."""
        seeds = check_seeds(seeds)
        horizon = cls.trajectory_steps(horizon)
        env = cls(**env_kwargs)
        if len(seeds) == 0:
            return Episodes([], np.zeros((0, env.observation_space.shape[0])), np.zeros(0, bool), np.zeros(0),
                            np.zeros(0))
        with _one_blas_thread():
            lanes = cls._rollout(env, seeds, policy, horizon, nthread, on_steps or (lambda k: None))
        return Episodes([r for lane in lanes for r in lane.result()],
                        *(np.concatenate([getattr(lane, k) for lane in lanes])
                          for k in ("final", "terminated", "x_start", "x_end")))

    @classmethod
    def _rollout(cls, env, seeds, policy, horizon, nthread, on_steps) -> list[_Lane]:
        nthread = nthread or default_jobs()
        model = cls._batch_model(env)
        # Two lanes, each stepped by a thread of its own with half the simulation
        # threads: while one lane's physics runs (Batch.step releases the GIL) the
        # other lane evaluates its policy and rewards, and no simulation thread
        # waits at a barrier for a core the policy took.  One lane for small batches.
        # The split depends on the seeds only, so results do not depend on threads.
        parts = np.array_split(seeds, 2 if len(seeds) >= 2 * _MIN_LANE else 1)
        lanes = [_Lane(cls, env, model, part, horizon, max(1, nthread // len(parts))) for part in parts]
        lock, failed = threading.Lock(), threading.Event()  # the policy and progress calls take turns
        if len(lanes) == 1:
            lanes[0].run(policy, horizon, lock, on_steps, failed)
        else:
            with ThreadPoolExecutor(len(lanes)) as pool:
                futures = [pool.submit(lane.run, policy, horizon, lock, on_steps, failed) for lane in lanes]
                for f in futures:
                    f.result()
        return lanes

    @classmethod
    def _batch_model(cls, env):
        return env.model

    @classmethod
    def _start(cls, env, batch, f):
        return {}

    @classmethod
    def _drop(cls, ctx, keep):
        pass

    @classmethod
    def _before(cls, env, view, ctx, ids):
        """What the reward needs from before the step: by default the x position."""
        return view["qpos"][:, 0].copy()

    @classmethod
    def _position(cls, view, ctx):
        """(n,) the forward position (m) that v5's forward reward differentiates: ``qpos[0]``."""
        return view["qpos"][:, 0]

    @staticmethod
    def _ctrl_cost(env, act):
        return env._ctrl_cost_weight * np.sum(np.square(act), axis=1)


class InvertedDoublePendulumEnv(_FineMujoco, _IDPV5):
    """Gymnasium InvertedDoublePendulum-v5 at dt = 0.001 s, horizon 50,000 fine steps."""

    _bind = ("qpos", "qvel", "qfrc_constraint", "site_xpos")

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        q = v["qpos"]
        return np.concatenate([q[:, :1], np.sin(q[:, 1:]), np.cos(q[:, 1:]), np.clip(v["qvel"], -10, 10),
                               np.clip(v["qfrc_constraint"], -10, 10)[:, :1]], axis=1)

    @classmethod
    def _before(cls, env, view, ctx, ids):
        return None

    @classmethod
    def _reward(cls, env, v, act, before, ctx, batch, ids, active):
        x, y = v["site_xpos"][:, 0, 0], v["site_xpos"][:, 0, 2]
        terminated = y <= 1
        v1, v2 = v["qvel"][:, 1], v["qvel"][:, 2]
        # v5 squares np.float64 scalars with **, i.e. by pow(), which differs from x * x (NumPy's
        # ** 2 on arrays) in the last bit for about 1 value in 1,000; np.float_power rounds as pow()
        sq = np.float_power
        dist_penalty = 0.01 * sq(x, 2) + sq(y - 2, 2)
        vel_penalty = 1e-3 * sq(v1, 2) + 5e-3 * sq(v2, 2)
        alive_bonus = env._healthy_reward * ~terminated
        return alive_bonus - dist_penalty - vel_penalty, terminated


class _RunsForward:
    """v5 reward of Swimmer and HalfCheetah: forward velocity minus control cost; never terminates."""

    @classmethod
    def _reward(cls, env, v, act, before, ctx, batch, ids, active):
        x_velocity = (v["qpos"][:, 0] - before) / env.dt
        reward = env._forward_reward_weight * x_velocity - cls._ctrl_cost(env, act)
        return reward, np.zeros(len(reward), dtype=bool)


class SwimmerEnv(_RunsForward, _FineMujoco, _SwimmerV5):
    """Gymnasium Swimmer-v5 at dt = 0.001 s, horizon 40,000 fine steps."""

    horizon = 40_000

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        q = v["qpos"][:, 2:] if env._exclude_current_positions_from_observation else v["qpos"]
        return np.concatenate([q, v["qvel"]], axis=1)


class HalfCheetahEnv(_RunsForward, _FineMujoco, _HalfCheetahV5):
    """Gymnasium HalfCheetah-v5 at dt = 0.001 s, horizon 50,000 fine steps."""

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        q = v["qpos"][:, 1:] if env._exclude_current_positions_from_observation else v["qpos"]
        return np.concatenate([q, v["qvel"]], axis=1)


class HopperEnv(_FineMujoco, _HopperV5):
    """Gymnasium Hopper-v5 at dt = 0.001 s, horizon 50,000 fine steps."""

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        q = v["qpos"][:, 1:] if env._exclude_current_positions_from_observation else v["qpos"]
        return np.concatenate([q, np.clip(v["qvel"], -10, 10)], axis=1)

    @classmethod
    def _reward(cls, env, v, act, before, ctx, batch, ids, active):
        qpos, qvel = v["qpos"], v["qvel"]
        x_velocity = (qpos[:, 0] - before) / env.dt
        z, angle = qpos[:, 1], qpos[:, 2]
        state = np.concatenate([qpos, qvel], axis=1)[:, 2:]
        lo, hi = env._healthy_state_range
        zlo, zhi = env._healthy_z_range
        alo, ahi = env._healthy_angle_range
        healthy = (np.all((lo < state) & (state < hi), axis=1) & (zlo < z) & (z < zhi)
                   & (alo < angle) & (angle < ahi))
        reward = ((env._forward_reward_weight * x_velocity + healthy * env._healthy_reward)
                  - cls._ctrl_cost(env, act))
        terminated = ~healthy if env._terminate_when_unhealthy else np.zeros(len(reward), dtype=bool)
        return reward, terminated


class AntEnv(_FineMujoco, _AntV5):
    """Gymnasium Ant-v5 at dt = 0.001 s, horizon 50,000 fine steps.

    Defaults to ``include_cfrc_ext_in_observation=False`` (the observation of
    the shipped DAU policy).  See the module docstring for the contact forces.
    """

    _defaults = {"include_cfrc_ext_in_observation": False}
    _bind = ("qpos", "qvel", "xpos", "xquat", "cvel", "cdof", "cfrc_ext", "ncon")

    @classmethod
    def _batch_model(cls, env):
        # An accelerometer makes mj_forward run mj_rnePostConstraint, which
        # fills cfrc_ext; sensors do not feed back into the physics.
        spec = mujoco.MjSpec.from_file(env.fullpath)
        spec.body(env.model.body(1).name).add_site(name="mcquad_rnepost")
        spec.add_sensor(type=mujoco.mjtSensor.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname="mcquad_rnepost")
        model = spec.compile()
        model.opt.timestep = env.model.opt.timestep
        return model

    @classmethod
    def _start(cls, env, batch, f):
        m = env.model
        free = m.jnt_type == mujoco.mjtJoint.mjJNT_FREE
        hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
        if (not (free | hinge).all() or free.sum() != 1 or m.jnt_bodyid[free][0] != 1
                or (m.body_jntnum > 1).any()):
            raise InvalidArgument("AntEnv's contact forces need one free root joint and hinges, one per body")
        body = m.jnt_bodyid[hinge]
        ctx = {"main": m.body(env._main_body).id, "xy": None, "cfrc": np.zeros_like(f["cfrc_ext"]),
               "body": body, "parent": m.body_parentid[body], "qadr": m.jnt_qposadr[hinge],
               "dadr": m.jnt_dofadr[hinge], "axis": m.jnt_axis[hinge], "qpos0": m.qpos0[m.jnt_qposadr[hinge]],
               "bquat": m.body_quat[body]}
        ctx["xy"] = f["xpos"][:, ctx["main"], :2].copy()
        # Gymnasium's reset does not compute cfrc_ext: it is zero in the first observation.
        return ctx

    @classmethod
    def _drop(cls, ctx, keep):
        ctx["xy"] = ctx["xy"][keep]
        ctx["cfrc"] = ctx["cfrc"][keep]

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        q = v["qpos"][:, 2:] if env._exclude_current_positions_from_observation else v["qpos"]
        parts = [q, v["qvel"]]
        if env._include_cfrc_ext_in_observation:
            lo, hi = env._contact_force_range
            parts.append(np.clip(ctx["cfrc"], lo, hi)[:, 1:].reshape(len(q), -1))
        return np.concatenate(parts, axis=1)

    @classmethod
    def _before(cls, env, view, ctx, ids):
        return ctx["xy"]

    @classmethod
    def _position(cls, view, ctx):
        return view["xpos"][:, ctx["main"], 0]

    @staticmethod
    def _last_stage_state(ctx, v, qpos):
        """(qpos, qvel) of the last Runge-Kutta stage, rebuilt from its kinematics.

        The free root joint: position and orientation are the torso's xpos and
        xquat.  Hinge j of body b: the angle of conj(xquat[parent] * body_quat)
        * xquat[b] about the joint axis.  Velocities: cvel[b] = cvel[parent] +
        cdof * qvel, solved for qvel.  Rounding errors are about 1e-15.
        """
        n = len(qpos)
        xquat, cvel, cdof = v["xquat"], v["cvel"], v["cdof"]
        q = qpos.copy()
        q[:, 0:3] = v["xpos"][:, 1]
        q[:, 3:7] = xquat[:, 1]
        frame = _quat_mul(xquat[:, ctx["parent"]], ctx["bquat"])
        frame[..., 1:] *= -1  # its conjugate
        rel = _quat_mul(frame, xquat[:, ctx["body"]])
        angle = 2 * np.arctan2(np.sum(rel[..., 1:] * ctx["axis"], axis=-1), rel[..., 0]) + ctx["qpos0"]
        final = qpos[:, ctx["qadr"]]
        q[:, ctx["qadr"]] = final + (angle - final + np.pi) % (2 * np.pi) - np.pi
        qv = np.empty((n, cdof.shape[1]))
        qv[:, :6] = np.linalg.solve(np.swapaxes(cdof[:, :6], 1, 2), cvel[:, 1][..., None])[..., 0]
        d = cdof[:, ctx["dadr"]]
        rel = cvel[:, ctx["body"]] - cvel[:, ctx["parent"]]
        qv[:, ctx["dadr"]] = np.sum(d * rel, axis=-1) / np.sum(d * d, axis=-1)
        return q, qv

    @classmethod
    def _reward(cls, env, v, act, before, ctx, batch, ids, active):
        qpos, qvel = v["qpos"], v["qvel"]
        xy = v["xpos"][:, ctx["main"], :2].copy()
        x_velocity = ((xy - before) / env.dt)[:, 0]
        ctx["xy"] = xy
        cfrc = np.zeros_like(ctx["cfrc"])
        # Without contacts cfrc_ext is exactly zero, as in Gymnasium.
        touching = np.flatnonzero(v["ncon"] > 0)
        if len(touching):
            sims = touching if ids is None else active[touching]
            sub = {name: v[name][touching] for name in ("xpos", "xquat", "cvel", "cdof")}
            q4, v4 = cls._last_stage_state(ctx, sub, qpos[touching])
            saved = batch.state[sims]
            batch.qpos[sims] = q4
            batch.qvel[sims] = v4
            batch.forward(sims)
            batch.state[sims] = saved
            cfrc[touching] = batch.cfrc_ext[sims]
        ctx["cfrc"] = cfrc
        lo, hi = env._contact_force_range
        contact_cost = env._contact_cost_weight * np.sum(np.square(np.clip(cfrc, lo, hi)), axis=(1, 2))
        zlo, zhi = env._healthy_z_range
        state = np.concatenate([qpos, qvel], axis=1)
        healthy = np.isfinite(state).all(axis=1) & (zlo <= qpos[:, 2]) & (qpos[:, 2] <= zhi)
        reward = ((x_velocity * env._forward_reward_weight + healthy * env._healthy_reward)
                  - (cls._ctrl_cost(env, act) + contact_cost))
        terminated = ~healthy if env._terminate_when_unhealthy else np.zeros(len(reward), dtype=bool)
        return reward, terminated


class PusherEnv(_FineMujoco, _PusherV5):
    """Gymnasium Pusher-v5 at dt = 0.001 s, horizon 50,000 fine steps; never terminates.

    Observation (23,): arm ``qpos[:7]``, ``qvel[:7]``, then the positions (m) of
    the arm's tip, the object and the goal (``xpos`` of bodies ``tips_arm``,
    ``object``, ``goal``).  Reward, as v5: ``reward_dist + reward_ctrl + reward_near``
    with ``reward_near = -|object - tip| * 0.5``, ``reward_dist = -|object - goal| * 1``,
    ``reward_ctrl = -|action|^2 * 0.1`` (weights: the kwargs ``reward_*_weight``).
    The model integrates with Euler, so the positions ``env.step`` reads after
    ``mj_step`` are those of the state the step started from; the batch copies out
    the same ``xpos``.  The start state is ``env.reset(seed=s)``: the object
    uniform in [-0.3, 0] x [-0.2, 0.2] at least 0.17 m from the goal at (0, 0).
    :func:`object_goal_distances` gives the object-goal distance at the horizon.
    """

    _bind = ("qpos", "qvel", "xpos")

    @classmethod
    def _start(cls, env, batch, f):
        return {name: env.model.body(name).id for name in ("tips_arm", "object", "goal")}

    @classmethod
    def _obs(cls, env, v, ctx, ids):
        x = v["xpos"]
        return np.concatenate([v["qpos"][:, :7], v["qvel"][:, :7], x[:, ctx["tips_arm"]], x[:, ctx["object"]],
                               x[:, ctx["goal"]]], axis=1)

    @classmethod
    def _before(cls, env, view, ctx, ids):
        return None

    @classmethod
    def _reward(cls, env, v, act, before, ctx, batch, ids, active):
        x = v["xpos"]
        reward_near = -_norms(x[:, ctx["object"]] - x[:, ctx["tips_arm"]]) * env._reward_near_weight
        reward_dist = -_norms(x[:, ctx["object"]] - x[:, ctx["goal"]]) * env._reward_dist_weight
        reward_ctrl = -np.square(act).sum(axis=1) * env._reward_control_weight
        return reward_dist + reward_ctrl + reward_near, np.zeros(len(act), dtype=bool)


def object_goal_distances(seeds, policy, *, horizon: int | None = None, **env_kwargs) -> np.ndarray:
    """(S,) object-goal distances in metres at the horizon of Pusher episodes from each seed.

    ``|object - goal|`` (3-D, as in the v5 ``reward_dist``) in the observation after the
    last fine step of ``PusherEnv.rollout_episodes(seeds, policy, horizon=horizon)``.
    The shipped policy's target is a distance <= 0.05 m.
    """
    episodes = PusherEnv.rollout_episodes(seeds, policy, horizon=horizon, **env_kwargs)
    return object_goal_distance(episodes.final_obs)


def object_goal_distance(obs) -> np.ndarray:
    """(n,) ``|object - goal|`` in metres of (n, 23) Pusher observations."""
    obs = np.asarray(obs, np.float64)
    return _norms(obs[:, 17:20] - obs[:, 20:23])


def _norms(d):
    """Row norms of (n, 3) ``d``, each rounded as ``np.linalg.norm`` of that row alone."""
    return np.sqrt((d[:, None, :] @ d[:, :, None])[:, 0, 0])


def _quat_mul(a, b):
    """Hamilton products of quaternions (w, x, y, z), broadcast over leading axes."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([w, aw * bv + bw * av + np.cross(av, bv)], axis=-1)
