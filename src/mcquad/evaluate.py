"""Evaluate a policy in an environment under an observation budget: :func:`evaluate`.

Trajectory ``m`` is simulated from ``reset(seed=seed + m)`` (simulation is cheap; rewards are the
cost).  Its value is the return ``sum_k gamma**k r_k`` (``value="return"``, gamma per step, what a
Gymnasium loop and SB3's ``evaluate_policy`` report) or the paper's time integral
(``value="integral"``, gamma per unit of time); :mod:`mcquad.values` defines both and how a
sampler's estimate becomes either.  A sampler (the ``method``) decides which time points of each
trajectory are observed; each observed point costs one unit of the budget.  With ``reward=fn`` the
rewards are computed only at those points: while simulating, each step's ``(obs, action,
next_obs)`` is recorded, and ``fn`` is called lazily on the batches of steps the sampler requests (through
:class:`mcquad.quadrature.sources.CallbackSource`, each step at most once).

**Budget rule.**  Trajectories are taken in order m = 0, 1, 2, ...; the estimate uses the longest
prefix whose points fit in the budget, as the budgeted estimator of :mod:`mcquad.estimator`
does.  A method whose cost depends on the trajectory's length only (``uniform``, ``shared``'s
schedule) stops before the first trajectory that does not fit, without observing it.  Any other
method attempts it with the remaining budget as the reward source's cap; if it needs more, it is
dropped and evaluation stops.  The points it observed before the cap are real reward
evaluations: they are counted in ``points_used`` (and in ``points_dropped``), never in the
estimate.  So ``points_used <= budget`` always and, with ``reward=fn``, ``points_used`` is
exactly the number of ``fn`` evaluations.  With ``reward=None`` (the env's own rewards, which
come with the simulation) a trajectory's cost is known before it is charged, so the one that
does not fit costs nothing (pilots of ``auto`` and ``shared`` are charged what they observed either
way); the estimate is the same as with a ``fn`` returning the env's rewards.

**Interval.**  With ``interval="total"`` (the default) ``[ci_low, ci_high]`` holds the
Monte-Carlo and the quadrature error, by the one interval of :func:`mcquad.estimator.interval`:
a *bias probe* observes the first 16 trajectories (after auto's or shared's pilot) both by the
method and by a finer reference level (global adaptive within ``max(257, 8 n̄)`` points, the whole
trajectory where that reaches it; :func:`mcquad.estimator.reference_points`) on the same reward
source, so each step is read once; the method's returns on them enter the estimate like any
other, the reference's further points are charged to the budget (``probe_points``).  Their mean
difference ``b̂`` (standard error ``s_b``) estimates the bias, and the interval is
``V̂ ± (|b̂| + t_ν sqrt(s²/M + s_b²) + ρ)``, ``ρ`` a bound on the reference's own bias.  When the
reference would take more than a quarter of the budget, the interval is the Monte-Carlo one
(``interval="mc"``, with ``interval_note`` saying so and the budget that would afford the probe).
``interval="mc"``: the Student-t interval ``mean ± t_{(1+c)/2, M-1} s/√M`` of the sampling error
alone, which at few points per trajectory can exclude the value in nearly every run.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from . import quadrature as quad
from .errors import BudgetExhausted, InvalidArgument, McquadError, checked_reward
from .estimator import PROBES
from .policies.loaders import policy_name
from .progress import progress_bar


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The result of :func:`evaluate`.

    value : the estimate V̂, the mean of ``estimates`` (NaN when no trajectory fit the budget).
    ci_low, ci_high : the interval at ``confidence`` (NaN when M < 2): with ``interval="total"``
        the Monte-Carlo and the quadrature error, else the Student-t interval over ``estimates``.
    interval : ``"total"`` or ``"mc"`` (what ``ci_low``/``ci_high`` hold; ``"mc"`` with a note when
        the budget could not afford the bias probe: ``interval_note``).
    mc_half_width : the Monte-Carlo part ``t s / sqrt(M)``; quad_term : what the quadrature adds.
    bias_estimate, bias_se : the bias probe's estimate of the estimate's bias and its standard
        error; residual : the bound on the reference level's own bias; probe_points : the points
        the reference level read on the probe trajectories (within ``points_used``; 0 without a probe).
    n_trajectories : M, trajectories in the estimate.
    points_used : observations charged (<= budget): the estimate's, the pilot's, and those of a
        dropped trajectory (``points_dropped``); with ``reward=fn``, the evaluations of ``fn``.
    points_per_trajectory : ``points_used / n_trajectories``.
    method, param, options : the registered method that produced the estimates, its parameter and
        its options (``{"rule": "simpson"}``; auto: its choice), as
        :func:`mcquad.experiments.methods.resolve` reads them.
    estimates : (M,) per-trajectory return estimates; n_points : (M,) points each observed;
    seeds : (M,) their reset seeds.
    requested : the method asked for, as written (``"auto"``, ``"adaptive-coarse"``, ...).
    """

    value: float
    ci_low: float
    ci_high: float
    n_trajectories: int
    points_used: int
    points_per_trajectory: float
    method: str
    param: float
    estimates: np.ndarray = field(repr=False)
    n_points: np.ndarray = field(repr=False)
    seeds: np.ndarray = field(repr=False)
    budget: int = 0
    confidence: float = 0.95
    interval: str = "mc"
    interval_note: str = ""
    mc_half_width: float = math.nan
    quad_term: float = 0.0
    bias_estimate: float | None = None
    bias_se: float | None = None
    residual: float | None = None
    probe_points: int = 0
    points_dropped: int = 0
    requested: str = ""
    dt: float = 1.0
    gamma: float = 1.0
    env: str = ""
    value_kind: str = "return"
    env_kwargs: dict = field(default_factory=dict)
    policy: str = ""
    seed: int = 0
    horizon: int | None = None
    version: str = ""
    options: dict = field(default_factory=dict)

    def to_dict(self, arrays: bool = False) -> dict:
        """The fields as JSON-ready Python values; with ``arrays`` also the per-trajectory
        ``estimates``, ``points`` (points each observed) and ``seeds``."""
        d = asdict(self)
        per = {"estimates": d.pop("estimates").tolist(), "points": d.pop("n_points").tolist(),
               "seeds": d.pop("seeds").tolist()}
        if arrays:
            d.update(per)
        d["env_kwargs"] = {k: _jsonable(v) for k, v in d["env_kwargs"].items()}
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _jsonable(v):
    """``v`` if JSON can hold it, else its repr (an env kwarg may be any object)."""
    import json

    try:
        json.dumps(v)
        return v
    except (TypeError, ValueError):
        return repr(v)


# -- samplers ----------------------------------------------------------------------------------


def run_sampler(base: str, param, trajectories, *, dt: float, gamma: float, options: dict):
    """``(values (S,), n_points (S,))`` of one sampler on arrays or a reward source: a registered
    per-start method, or ``"fixed"`` (shared's schedule, ``param`` its indices)."""
    if base == "fixed":
        return quad.fixed_many(trajectories, param, dt=dt, gamma=gamma, **options)
    from .experiments.methods import get_method

    method = get_method(base)
    if method.per_start is None:
        raise InvalidArgument(f"method {base!r} is budget-aware: it has no per-start sampler")
    return method.per_start(trajectories, param, dt=dt, gamma=gamma, **options)


class _Stream:
    """Trajectories ``seed, seed+1, ...``, simulated in chunks, handed out in order as ``(seed, episode)``.

    An episode is the env's (L,) rewards, or with a reward function the recorded steps
    (:class:`mcquad.envs.gymnasium_any.Episode`).
    """

    def __init__(self, cls, policy, env_kwargs, horizon, seed, reward, chunk=16):
        from .envs.gymnasium_any import GymnasiumBatched

        self.cls, self.policy, self.kw, self.horizon = cls, policy, env_kwargs, horizon
        self.reward, self.next_seed, self.chunk = reward, int(seed), chunk
        self.buffer: list = []
        self.simulated = 0
        try:  # the most steps an episode may take, when the env says (None: unknown)
            self.longest = cls.trajectory_steps(horizon, **env_kwargs)
        except McquadError:
            self.longest = None
        # Gymnasium envs are built once, on the first chunk that needs them, and stepped again after
        self.pool = [] if issubclass(cls, GymnasiumBatched) else None

    bar = None
    steps = 0  # (trajectory, step) pairs simulated
    _shown = -math.inf  # when the bar last showed them

    def charge(self, points: int) -> None:
        """Show ``points`` more observations charged (and the trajectories simulated so far)."""
        if self.bar is not None:
            self.bar.update(points)
            self.bar.set_postfix(trajectories=self.simulated, steps=self.steps, refresh=False)

    def _on_steps(self, k: int) -> None:
        """While a chunk is simulated: show its steps (at once the first time, then every half second),
        so that the bar moves before the first observation is charged, whatever the budget."""
        self.steps += k
        now = time.monotonic()
        if self.bar is not None and now - self._shown >= 0.5:
            self._shown = now
            self.bar.set_postfix(trajectories=self.simulated, steps=self.steps)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.pool:
            from .envs.gymnasium_any import close_pool

            close_pool(self.pool)

    def peek(self, k: int) -> list:
        """The next ``k`` (seed, episode) pairs, simulating more when needed (not consumed)."""
        from .collect import STEP_BYTES, chunk_for_memory

        while len(self.buffer) < k:
            # a rollout reserves its whole horizon per start: as many as fit in memory at a time (a recorded
            # step also keeps its observations and action, counted as 8 rewards)
            size = chunk_for_memory(max(k - len(self.buffer), self.chunk), self.longest,
                                    step_bytes=STEP_BYTES * (1 if self.reward is None else 8))
            seeds = np.arange(self.next_seed, self.next_seed + size, dtype=np.int64)
            self.next_seed += size
            run = self.cls.rollout_batch if self.reward is None else self.cls.rollout_record
            extra = {} if self.pool is None else {"pool": self.pool}
            if self.bar is not None and not self.bar.disable:
                extra["on_steps"] = self._on_steps
            self.buffer.extend(zip(seeds.tolist(), run(seeds, self.policy, horizon=self.horizon, **extra,
                                                       **self.kw)))
            self.simulated += len(seeds)
        return self.buffer[:k]

    def take(self, k: int) -> list:
        out = self.peek(k)
        del self.buffer[:k]
        return out

    def source(self, episodes, cap: int, *, lazy: bool = False):
        """Sampler input for ``episodes``: reward arrays, or a lazy source of at most ``cap`` evaluations.

        The lazy source (always with a reward function; with the env's rewards when ``lazy``)
        answers each request of the sampler with one call, on the requested steps of all the
        episodes together.
        """
        from .quadrature.sources import CallbackSource

        if self.reward is None and not lazy:
            return list(episodes)
        if self.reward is None:
            flat_rewards = np.concatenate(episodes)
            offsets = np.concatenate([[0], np.cumsum([len(e) for e in episodes])]).astype(np.int64)
            return CallbackSource(
                np.diff(offsets),
                lambda traj, idx: flat_rewards[offsets[traj] + idx],
                max_evaluations=int(cap),
            )
        fn = self.reward
        offsets = np.concatenate([[0], np.cumsum([len(e) for e in episodes])]).astype(np.int64)
        obs, act, nxt = (
            np.concatenate([getattr(e, k) for e in episodes]) for k in ("obs", "actions", "next_obs")
        )

        def values(traj, idx):
            flat = offsets[traj] + idx
            try:
                out = fn(obs[flat], act[flat], nxt[flat])
            except McquadError:
                raise
            except Exception as e:
                raise InvalidArgument(
                    f"reward function {policy_name(fn)!r} raised {type(e).__name__} on {len(flat)} steps "
                    f"(obs {obs[flat].shape}, actions {act[flat].shape}): {' '.join(str(e).split())}"
                ) from None
            try:
                return np.asarray(out, np.float64).reshape(-1)
            except (TypeError, ValueError) as e:
                raise InvalidArgument(f"reward function {policy_name(fn)!r} must return numbers: {e}") from None

        return CallbackSource(np.diff(offsets), values, max_evaluations=int(cap))


def _cost_bound(base, param, L: int, cache: dict, *, dt, gamma, options) -> tuple[int, bool]:
    """``(the most points the sampler can observe on L samples, whether that is its exact cost)``: the
    method's declared bound (:meth:`mcquad.experiments.methods.Method.cost_bound`); a schedule's is exact."""
    from .experiments.methods import get_method

    key = (base, L)
    if key not in cache:
        if base == "fixed":  # the pivots depend on L only
            cache[key] = int(run_sampler(base, param, [np.zeros(L)], dt=dt, gamma=gamma, options=options)[1][0]), True
        else:
            cache[key] = get_method(base).cost_bound(param, L, options)
    return cache[key]


def _finisher(value_kind: str, gamma: float):
    """``finish(values, n_points, source)``: a sampler's (S,) values as ``value_kind`` (:mod:`mcquad.values`).

    ``source`` is what the sampler read: a list of (L,) reward arrays or a lazy source, whose cache
    answers for the observed steps without new evaluations.
    """
    from .values import returns_from_arrays, returns_from_integrals

    def finish(values, n_points, source):
        if value_kind == "integral":
            return np.asarray(values, np.float64)
        if isinstance(source, list):
            return returns_from_arrays(values, n_points, source, gamma)
        return returns_from_integrals(
            values, n_points, source.lengths,
            lambda j, idx: source.values(np.full(len(idx), j, np.int64), np.asarray(idx, np.int64)), gamma)

    return finish


def _spend(stream: _Stream, base, param, options, remaining: int, *, dt, gamma, finish, limit=None,
           episodes=None):
    """Observe trajectories until the budget rule stops: ``(estimates, n_points, seeds, dropped points)``.

    Trajectories go to the sampler in batches whose most possible points fit in what is left, so
    a batch never runs out; a single trajectory that might not fit is attempted alone (capped).
    ``limit``: at most this many trajectories; ``episodes``: a list that receives the episodes of
    the trajectories kept in the estimate.
    """
    est: list[float] = []
    pts: list[int] = []
    seeds: list[int] = []
    cache: dict = {}
    kw = dict(dt=dt, gamma=gamma, options=options)
    bounds = [0, 0]  # sum and count of the bounds seen: how many more trajectories the rest may buy
    while remaining > 0 and (limit is None or len(est) < limit):
        batch: list = []
        room = remaining
        while limit is None or len(est) + len(batch) < limit:
            if batch and room <= 0:  # no trajectory fits in nothing: none more is simulated
                break
            if bounds[1]:  # simulate about what the budget can still buy, not more
                stream.chunk = int(np.clip(math.ceil(room * bounds[1] / max(bounds[0], 1)), 1, 256))
            elif stream.longest:  # none seen yet: what it buys if every episode runs to the limit
                top, _ = _cost_bound(base, param, stream.longest, cache, **kw)
                stream.chunk = int(np.clip(math.ceil(room / max(top, 1)), 1, stream.chunk))
            ((seed, ep),) = stream.peek(len(batch) + 1)[-1:]
            bound, exact = _cost_bound(base, param, len(ep), cache, **kw)
            bounds[0] += bound
            bounds[1] += 1
            if bound > room:
                break
            batch.append((seed, ep))
            room -= bound
            if len(batch) >= 256:
                break
        if not batch:
            if exact:  # its cost is known: stop before it, observing nothing
                return est, pts, seeds, 0
            batch = [(seed, ep)]  # attempted alone with what is left
        stream.take(len(batch))
        src = stream.source([ep for _, ep in batch], remaining)
        try:
            v, n = run_sampler(base, param, src, **kw)
        except BudgetExhausted:
            return est, pts, seeds, int(src.n_evaluations)
        if n.sum() > remaining:  # the env's rewards: the cost is known before it is charged
            return est, pts, seeds, 0
        est += finish(v, n, src).tolist()
        if episodes is not None:
            episodes += [ep for _, ep in batch]
        stream.charge(int(n.sum()))
        pts += n.tolist()
        seeds += [s for s, _ in batch]
        remaining -= int(n.sum())
    return est, pts, seeds, 0


# -- the bias probe (interval="total") -----------------------------------------------------------

PROBE_SHARE = 0.25  # the most of the budget the bias probe's reference level may take


@dataclass
class _ProbeObs:
    """What the probe trajectories gave: per probe trajectory (P,) the method's return, the
    reference's, the reference's residual (reference minus the same at half its points, 0 where it
    observed the whole trajectory) and the pilot level's return (auto, shared: NaN until set)."""

    method: np.ndarray
    reference: np.ndarray
    residual: np.ndarray
    source: Any  # the probe's own reward source: what it read is what it costs
    pilot: np.ndarray | None = None

    @property
    def points(self) -> int:
        """The points the probe's reference (and pilot) level read: charged to the budget."""
        return int(self.source.n_evaluations)


def _bias_probe(stream: _Stream, base, param, options, remaining: int, budget: int, *, dt, gamma, finish,
                n_probes: int):
    """The bias probe: the next ``n_probes`` trajectories, taken by the budget rule as any others
    (:func:`_spend`; their returns enter the estimate), then observed again by the reference level
    of :func:`mcquad.estimator.reference_points` on a reward source of their own (global adaptive
    within ``R`` points, and within ``R/2`` for its residual, which reads a subset of the same).

    Returns ``(probe observations or None, estimates, n_points, seeds, points dropped, note)``:
    None with a note when fewer than ``n_probes`` trajectories fit, or when the reference would take
    more than ``PROBE_SHARE`` of the budget or more than is left."""
    from .estimator import reference_points

    episodes: list = []
    est, pts, seeds, dropped = _spend(stream, base, param, options, remaining, dt=dt, gamma=gamma, finish=finish,
                                      limit=n_probes, episodes=episodes)
    spent = sum(pts) + dropped
    if len(est) < n_probes:
        return None, est, pts, seeds, dropped, "the budget ran out before the bias probe's trajectories"
    lengths = np.array([len(ep) for ep in episodes], np.int64)
    R = reference_points(float(np.mean(pts)), int(lengths.max()))
    need = int(np.minimum(lengths, R).sum())
    if need > min(remaining - spent, int(PROBE_SHARE * budget)):
        note = (f"the budget cannot afford the bias probe of interval='total' (about {need:,} points on "
                f"{n_probes} trajectories, {PROBE_SHARE:.0%} of the budget at most): the interval is "
                f"the Monte-Carlo one; a budget of about {int(need / PROBE_SHARE):,} affords it")
        return None, est, pts, seeds, dropped, note
    src = stream.source(episodes, need, lazy=True)
    g, gn = quad.global_adaptive_many(src, max_points=R, dt=dt, gamma=gamma)
    whole = np.asarray(gn) >= lengths
    if whole.any():  # every step read: the fine-grid return itself
        g = np.where(whole, quad.full_many(src, dt=dt, gamma=gamma), g)
    ref = np.asarray(finish(g, gn, src), np.float64)
    gh, ghn = quad.global_adaptive_many(src, max_points=max(2, (R + 1) // 2), dt=dt, gamma=gamma)
    residual = np.where(whole, 0.0, ref - np.asarray(finish(gh, ghn, src), np.float64))
    obs = _ProbeObs(np.asarray(est, np.float64), ref, residual, src)
    return obs, est, pts, seeds, dropped, ""


def _probe_result(obs: _ProbeObs | None, n_method: int, n_pilot: int, confidence: float):
    """The :class:`mcquad.estimator.Probe` of an evaluation whose estimate averages ``n_pilot``
    pilot returns (auto's, shared's) and ``n_method`` returns of the method: the errors are those
    of the same mixture, ``(n_pilot (pilot - ref) + n_method (method - ref)) / (n_pilot + n_method)``."""
    from .estimator import probe_of

    if obs is None:
        return None
    e = obs.method - obs.reference
    if n_pilot and obs.pilot is not None:
        w = n_pilot / (n_pilot + n_method)
        e = w * (obs.pilot - obs.reference) + (1 - w) * e
    return probe_of(e, obs.residual, obs.points, confidence=confidence)


# -- auto ----------------------------------------------------------------------------------------


def _auto(stream: _Stream, budget: int, pilot_fraction: float, *, dt, gamma, rng, finish, n_pilot=8,
          max_pilots=64, probes=4):
    """Pilot, choose (mcquad.experiments.methods.auto.choose), spend: see :func:`evaluate`'s ``method="auto"``."""
    from .experiments.methods.auto import _surrogates, choose, noise_from_differences
    from .experiments.methods.per_start import GLOBAL, UNIFORM
    from .experiments.methods.pilots import MAX_PILOT_POINTS, pilot_sizes
    from .experiments.methods.registry import per_start_methods

    # Sized as experiments.methods.auto.auto_trials sizes its pilot.
    first = stream.peek(n_pilot)
    per, n = pilot_sizes(float(np.mean([len(e) for _, e in first])), budget, pilot_fraction, n_pilot,
                         MAX_PILOT_POINTS, max_pilots)
    seeds, eps = zip(*stream.take(n))
    spent, pvals, pivs, full = 0, [], [], []
    d1, d2 = [], []
    for ep in eps:
        L = len(ep)
        src = _Recorder(stream.source([ep], budget - spent, lazy=True))
        try:
            v, n = quad.global_adaptive_many(src, max_points=per, dt=dt, gamma=gamma)
            if L >= 3 and probes:  # the noise probe of auto._probe_noise, on the same source
                i = rng.integers(0, L - 2, size=probes)
                r0, r1, r2 = (src.values(np.zeros(probes, np.int64), i + k) for k in range(3))
                d1.append(r1 - r0)
                d2.append(r2 - r0)
        except BudgetExhausted:
            spent += src.n_evaluations
            return None, spent
        spent += src.n_evaluations
        pvals.append(float(finish(v, n, src)[0]))
        pivs.append(np.array(sorted(src.first_seen), np.int64))
        full.append(src.dense(L))
    noise = noise_from_differences(d1, d2)
    # _surrogates reads each trajectory only at its pivots, which the pilot has observed.
    sur, clean = _surrogates(full, range(len(full)), pivs, noise, rng)
    rows = choose(sur, per, budget - spent, float(np.var(pvals, ddof=1)), dt=dt, gamma=gamma,
                  methods=per_start_methods(), uniform=UNIFORM, global_=GLOBAL, clean=clean).rows
    # mlmc's estimate is not one return per trajectory, so it is left out here.
    best = min((r for r in rows if r.candidate.method.kind == "per_start"), key=lambda r: r.mse)
    cand, param, bias, bias_se, keep = best.candidate, best.param, best.bias, best.bias_se, best.keep_pilot
    return (cand, param, keep, bias, bias_se, pvals, [len(p) for p in pivs], list(seeds)), spent


class _Recorder:
    """A one-trajectory lazy reward source that remembers what was read (the pilot's pivots)."""

    def __init__(self, inner):
        self.inner = inner
        self.lengths = inner.lengths
        self.seen: dict[int, float] = {}
        self.first_seen: list[int] = []

    @property
    def n_evaluations(self) -> int:
        return self.inner.n_evaluations

    def values(self, traj, idx):
        idx = np.asarray(idx, np.int64)
        out = self.inner.values(np.asarray(traj, np.int64), idx)
        for i, v in zip(idx.tolist(), out.tolist()):
            if i not in self.seen:
                self.seen[i] = v
                self.first_seen.append(i)
        return out

    def dense(self, L):
        r = np.zeros(L)
        for i, v in self.seen.items():
            r[i] = v
        return r


# -- the function --------------------------------------------------------------------------------


def _resolve_env(env, dt, env_kwargs, lazy):
    """The batched env class to simulate ``env`` with, and its name; ``dt`` checked (positive,
    finite, and the env's own time step where it has one: :func:`mcquad.envs.gymnasium_any.check_dt`)."""
    from .envs import _ENVS, env_class
    from .envs.gymnasium_any import adapter, check_dt

    check_dt(dt)
    if isinstance(env, str) and env in _ENVS:
        native = env_class(env)
        own = _trajectory_dt(native, env_kwargs)
        check_dt(dt, own=own, env_id=env, what="its time per sample, in fine steps")
        if lazy:  # the fast simulators record no observations: step the Env, timed as the native class
            return adapter(env, dt=native.fine_dt(**env_kwargs), trajectory_dt=own), env
        return native, env
    cls = adapter(env, dt=dt)
    return cls, env if isinstance(env, str) else cls.env_id


def _trajectory_dt(cls, env_kwargs) -> float:
    """The env's time per sample, as collect() stores it (1.0, time in steps, unless the class says)."""
    return float(getattr(cls, "trajectory_dt", lambda **kw: 1.0)(**env_kwargs))


_MAX_SEED = 2**62  # trajectory m resets with seed + m, an int64 for any budget


def _check(budget, gamma, confidence, seed, value):
    """The scalar arguments, by the quadrature layer's checks where it has them (a bool is no number)."""
    from .quadrature.validate import integer, validate
    from .values import check_value_kind

    integer(budget, "budget", 1)
    validate(gamma=gamma)
    if not (isinstance(confidence, float) and 0 < confidence < 1):
        raise InvalidArgument(f"confidence must be a float in (0, 1), got {confidence!r}")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= _MAX_SEED
    ):
        raise InvalidArgument(f"seed must be None or an integer in [0, {_MAX_SEED:,}], got {seed!r}")
    check_value_kind(value)


def fresh_seed() -> int:
    """A seed from the operating system's entropy, in [0, 2**31) (short enough to retype)."""
    return int(np.random.SeedSequence().generate_state(1)[0] >> 1)


def evaluate(
    env,
    policy,
    *,
    budget: int,
    method: str = "auto",
    param=None,
    reward=None,
    value: str = "return",
    gamma: float = 1.0,
    dt: float | None = None,
    seed: int | None = None,
    confidence: float = 0.95,
    env_kwargs: dict | None = None,
    horizon: int | None = None,
    options: dict | None = None,
    batched: bool | None = None,
    deterministic: bool = True,
    interval: str = "total",
    progress: bool = False,
) -> Evaluation:
    """Estimate the value of ``policy`` in ``env`` from at most ``budget`` reward observations.

    Parameters
    ----------
    env : an mcquad env id, any registered Gymnasium id, a ``gymnasium.Env`` or a factory of one.
    policy : a shipped policy name, a spec (``module:attr``, ``file.py:attr``, ``sb3:model.zip``,
        ``onnx:policy.onnx``), a callable ``policy(obs)`` / ``policy(obs, t)`` (batched or single,
        with or without a keyword ``rng``), a Stable-Baselines3 model of any algorithm or a torch
        ``nn.Module`` (see :mod:`mcquad.policies.loaders`).
    budget : B, observations the whole evaluation may charge (pilot included).
    method : a registered method's name (:data:`mcquad.experiments.methods.METHODS`: ``uniform``,
        ``adaptive``, ``global``, ``causal``, ``neighbour``, ``learner1d``, ``shared``, ``auto``, and
        any method registered since), or an alias of a name and one option (``adaptive-coarse``,
        ``uniform-simpson``), read by :func:`mcquad.experiments.methods.resolve`.
    param : the method's parameter (``h``, ``tol`` in value units, ``max_points``, ``n``; auto:
        the share of B its pilot may use, default 0.2); required except for auto.
    reward : None (the env's reward) or ``fn(obs (k, *obs_shape), action (k, *act_shape),
        next_obs (k, *obs_shape)) -> (k,)`` rewards, called only for observed steps.
    value : ``"return"`` (default): ``sum_k gamma**k r_k`` with gamma per step, the number a
        Gymnasium loop or SB3's ``evaluate_policy`` reports; ``"integral"``: the paper's
        ``integral gamma**t r(t) dt`` with gamma per unit of time (:mod:`mcquad.values`).
    gamma : the discount, per step (return) or per unit of time (integral).
    dt : time per step when the env has no ``unwrapped.dt`` (see :mod:`mcquad.envs.gymnasium_any`);
        it scales the integral only (and the time ``t`` a policy receives).  An env with its own
        time step (``unwrapped.dt``; an mcquad env's samples, 1 fine step) takes only that one: the
        env's dynamics use it, so another is refused (:func:`mcquad.envs.gymnasium_any.check_dt`).
    seed : trajectory m starts from ``reset(seed=seed + m)``; None (default) draws a fresh seed,
        reported as ``Evaluation.seed``, so that passing it again reproduces the result.
    confidence : the interval's nominal coverage.
    interval : ``"total"`` (default): the interval holds the Monte-Carlo and the quadrature error
        (a bias probe of 16 trajectories observed also by a finer reference level, charged to the
        budget; see the module docstring); ``"mc"``: the Student-t interval of the Monte-Carlo
        error alone.
    env_kwargs : keyword arguments of the env (``gymnasium.make(id, **env_kwargs)``).
    horizon : at most this many steps per trajectory (default: the env's own limit).
    options : the method's options (``{"rule": "simpson"}``, ``{"accept": "coarse"}``, ``{"min_step": 2}``
        for causal), each checked as a sweep spec's are.
    batched : whether the policy takes a batch of observations (default: its ``batched``
        attribute, else decided by the shapes it returns).
    deterministic : an SB3 model's deterministic actions (default), or sampled ones when False.
    A policy with an ``rng`` keyword receives a ``numpy.random.Generator`` derived from ``seed``.
    progress : show a progress bar: observations charged of the budget, and the trajectories and
        steps simulated, shown while a chunk is simulated (so it moves before anything is charged).

    Returns an :class:`Evaluation`; the module docstring states the budget rule and the interval.

    Example::

        res = mcquad.evaluate("Pendulum-v1", policy, budget=20_000, seed=0)
        res.value, (res.ci_low, res.ci_high), res.value_kind   # a return, as a Gymnasium loop sums it
    """
    _check(budget, gamma, confidence, seed, value)
    if interval not in ("total", "mc"):
        raise InvalidArgument(f"interval must be 'total' or 'mc', got {interval!r}")
    if seed is None:
        seed = fresh_seed()
    seed = int(seed)
    if reward is not None and not callable(reward):
        raise InvalidArgument(
            f"reward must be None or a callable fn(obs, action, next_obs), got {type(reward).__name__}"
        )
    requested = method
    chosen, opts = _method(method, param, options)
    method = chosen.name
    param = chosen.check_value(chosen.default if param is None else param,
                               f"param ({chosen.parameter} of {chosen.name})")
    base = method
    env_kwargs = dict(env_kwargs or {})
    from .policies import load
    from .policies.loaders import wrap
    from .values import sampler_dt
    from .version import __version__

    name = policy_name(policy)
    if isinstance(policy, str):
        policy = load(policy, deterministic=deterministic)
    policy = wrap(policy, name=name, batched=batched, deterministic=deterministic,
                  rng=np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))))
    reward = checked_reward(reward) if reward is not None else None  # non-numeric or NaN rewards: one line
    cls, env_name = _resolve_env(env, dt, env_kwargs, reward is not None)
    step_dt = _trajectory_dt(cls, env_kwargs)
    sdt = sampler_dt(value, step_dt)
    finish = _finisher(value, float(gamma))
    stream = _Stream(cls, policy, env_kwargs, horizon, seed, reward)
    stream.bar = progress_bar(int(budget), "evaluate", enabled=progress, unit="obs")
    with contextlib.closing(stream):
        common = dict(
            budget=int(budget),
            confidence=confidence,
            requested=requested,
            dt=step_dt,
            gamma=float(gamma),
            env=str(env_name),
            value_kind=value,
            env_kwargs=env_kwargs,
            policy=policy.name,
            seed=seed,
            horizon=horizon,
            version=__version__,
        )
        spent, extra_est, extra_pts, extra_seeds = 0, [], [], []
        pilot_points: tuple[int, dict] | None = None  # the pilot level their estimate averages too (auto, shared)
        if method == "auto":
            f = float(param)
            rng = np.random.default_rng(seed)
            chosen, spent = _auto(stream, int(budget), f, dt=sdt, gamma=float(gamma), rng=rng, finish=finish)
            stream.charge(spent)
            if chosen is None:
                return _result([], [], [], spent, "auto", f, spent, common, options=opts)
            cand, param, keep, _, _, pvals, pcounts, pseeds = chosen
            method = base = cand.method.name
            opts = dict(cand.options)
            if keep:
                extra_est, extra_pts, extra_seeds = pvals, pcounts, pseeds
                pilot_points = (max(pcounts), {})
        sampler_param, run_opts = param, opts  # what the sampler of the rest runs with
        if method == "shared":
            base, sampler_param, spent, extra_est, extra_pts, extra_seeds = _shared(
                stream, int(param), int(budget), opts, dt=sdt, gamma=float(gamma), finish=finish
            )
            stream.charge(spent)
            if base is None:
                return _result([], [], [], spent, "shared", param, spent, common, options=opts)
            run_opts = {"rule": opts.get("rule", "trapezoid")}  # the schedule's
            pilot_points = (int(opts.get("pilot_points") or 2 * int(param)), run_opts)
        n_pilot = len(extra_est)
        obs, note, p_dropped = None, "", 0
        if interval == "total":
            obs, p_est, p_pts, p_seeds, p_dropped, note = _bias_probe(
                stream, base, sampler_param, run_opts, int(budget) - spent, int(budget), dt=sdt,
                gamma=float(gamma), finish=finish, n_probes=PROBES)
            if obs is not None and n_pilot and pilot_points is not None:  # the pilot level, read within R
                pv, pn = quad.global_adaptive_many(obs.source, max_points=pilot_points[0], dt=sdt,
                                                   gamma=float(gamma), **pilot_points[1])
                obs.pilot = np.asarray(finish(pv, pn, obs.source), np.float64)
            reference = obs.points if obs is not None else 0
            spent += reference + p_dropped + sum(p_pts)
            stream.charge(reference)  # _spend charged the method's own points
            extra_est, extra_pts, extra_seeds = extra_est + p_est, extra_pts + p_pts, extra_seeds + p_seeds
        est, pts, seeds, dropped = _spend(
            stream, base, sampler_param, run_opts, int(budget) - spent, dt=sdt, gamma=float(gamma), finish=finish
        )
        used = spent + sum(pts) + dropped
        probe = _probe_result(obs, len(extra_est) - n_pilot + len(est), n_pilot, confidence)
        return _result(extra_est + est, extra_pts + pts, extra_seeds + seeds, used, method, param,
                       dropped + p_dropped, common, probe=probe, note=note if interval == "total" else "",
                       options=opts)


def _method(method, param, options):
    """``(the registered method, its options)`` for ``method`` as written, refused unless evaluate runs it."""
    from .experiments.methods import METHODS, resolve

    m, opts = resolve(method, options, where="method")
    if m.per_start is None and m.name not in ("auto", "shared"):
        runs = ", ".join(n for n, x in METHODS.items() if x.per_start is not None or n in ("auto", "shared"))
        raise InvalidArgument(f"method {m.name!r} runs in sweeps only; evaluate runs {runs}")
    if param is None and m.default is None:
        raise InvalidArgument(f"method {method!r} needs param (its {m.parameter})")
    return m, opts


def _shared(stream, n, budget, opts, *, dt, gamma, finish):
    """``shared``: a pilot of ``pilot`` trajectories by global adaptive within 2n points, whose pivots give
    one schedule of n points (:func:`mcquad.experiments.methods.shared.schedule_from_pilots`) for the rest."""
    from .experiments.methods.shared import schedule_from_pilots

    rule = {"rule": opts.get("rule", "trapezoid")}
    pp = int(opts.get("pilot_points") or 2 * n)
    spent, est, pts, seeds, pivs = 0, [], [], [], []
    for _ in range(int(opts.get("pilot", 4))):
        ((seed, ep),) = stream.take(1)
        src = _Recorder(stream.source([ep], budget - spent, lazy=True))
        try:
            v, k = quad.global_adaptive_many(src, max_points=pp, dt=dt, gamma=gamma, **rule)
        except BudgetExhausted:
            return None, n, spent + src.n_evaluations, [], [], []
        spent += int(k[0])
        est.append(float(finish(v, k, src)[0]))
        pts.append(int(k[0]))
        seeds.append(seed)
        pivs.append(sorted(src.first_seen))
    return "fixed", schedule_from_pilots(pivs, n), spent, est, pts, seeds  # the schedule: rule only


def _result(est, pts, seeds, used, method, param, dropped, common, *, probe=None, note="",
            options=None) -> Evaluation:
    """The :class:`Evaluation` of per-trajectory estimates, its interval by :func:`mcquad.estimator.interval`
    (the total one with a bias probe, else the Student-t one)."""
    from .estimator import interval as make_interval

    est = np.asarray(est, np.float64)
    M = len(est)
    parts: dict = {"interval": "mc", "interval_note": note}
    lo = hi = math.nan
    if M >= 2:
        iv = make_interval(float(est.mean()), float(est.std(ddof=1)), M, probe=probe,
                           kind="total" if probe is not None else "mc", confidence=common["confidence"])
        lo, hi = float(iv.low), float(iv.high)
        parts.update(interval=iv.kind, mc_half_width=float(iv.mc_half_width), quad_term=float(iv.quad_term))
        if probe is not None:
            parts.update(bias_estimate=float(iv.bias_estimate), bias_se=float(iv.bias_se),
                         residual=float(iv.residual), probe_points=int(probe.points[0]))
    return Evaluation(
        value=float(est.mean()) if M else math.nan,
        ci_low=lo,
        ci_high=hi,
        n_trajectories=M,
        points_used=int(used),
        points_per_trajectory=used / M if M else math.nan,
        method=method,
        param=float(param) if param is not None else math.nan,
        options=dict(options or {}),
        estimates=est,
        n_points=np.asarray(pts, np.int64),
        seeds=np.asarray(seeds, np.int64),
        points_dropped=int(dropped),
        **parts,
        **common,
    )
