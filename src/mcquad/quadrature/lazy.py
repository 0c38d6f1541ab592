"""Running the samplers against a reward source: ask a batch, compute it, tell, resume.

A reward source (:mod:`.sources`) computes a reward only when a sampler observes it.  Every
sampler's decisions are written once, as a compiled state machine next to its array kernel
(:mod:`.bisection` for adaptive, :mod:`.global_adaptive`, :mod:`.causal`, :mod:`.neighbour`): it
runs until it needs rewards it has not seen, *asks* for them, and resumes where it stopped once
they are *told*.  This module holds what every sampler shares:

- :class:`Observed`: the rewards read so far (a ragged float64 buffer, NaN where unread, and a
  mask), filled by **one** ``source.values`` call per round;
- :func:`drive`: advances a list of :class:`Walk` objects (one per trajectory and parameter) in
  lockstep, so that a round asks the points of every trajectory at once.  How much a round asks
  is each sampler's: adaptive asks one level of its bisection tree, global the halves of each
  trajectory's worst node, causal and neighbour one point per trajectory;
- :func:`run`: the samplers whose points are known in advance (full, uniform, fixed): one request
  for every pivot, then the array kernel over the buffer, which reads only its pivots and so gives
  the array path's values and counts by construction.

On arrays (every reward known) the machines run straight through in their batch loops, never
asking: the same code, so a reward source gives the array path's values and counts bitwise.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidArgument
from .kernels import uniform_pivots
from .validate import check_lengths


class Observed:
    """Rewards read so far from ``source``: a ragged float64 buffer (NaN where unread) and a mask.

    Without a source (``rewards`` and ``offsets`` given) every reward is known."""

    def __init__(self, source=None, *, rewards=None, offsets=None):
        self.source = source
        if source is None:  # every reward known: arrays
            self.offsets = offsets
            self.lengths = np.diff(offsets)
            self.rewards = np.asarray(rewards, np.float64)
            self.known = np.ones(self.rewards.shape[0], bool)
            return
        self.lengths = check_lengths(source.lengths, "source.lengths")
        self.offsets = np.zeros(len(self.lengths) + 1, np.int64)
        np.cumsum(self.lengths, out=self.offsets[1:])
        self.rewards = np.full(int(self.offsets[-1]), np.nan)
        self.known = np.zeros(int(self.offsets[-1]), bool)

    def __len__(self) -> int:
        return len(self.lengths)

    def trajectory(self, s: int) -> np.ndarray:
        """A view of trajectory s's buffer: filled in place by :meth:`fetch`."""
        return self.rewards[self.offsets[s]:self.offsets[s + 1]]

    def known_of(self, s: int) -> np.ndarray:
        """A view of trajectory s's mask of rewards read."""
        return self.known[self.offsets[s]:self.offsets[s + 1]]

    def fetch(self, flat: np.ndarray) -> None:
        """Read the rewards at the flat buffer positions ``flat`` not read yet, in one request."""
        if self.source is None:
            return
        need = np.unique(flat)
        need = need[~self.known[need]]
        if need.size == 0:
            return
        traj = np.searchsorted(self.offsets, need, side="right") - 1
        idx = need - self.offsets[traj]
        v = np.asarray(self.source.values(traj, idx), dtype=np.float64)
        if v.shape != need.shape:
            raise InvalidArgument(f"the reward source returned shape {v.shape} for {need.size} "
                                  "requested rewards")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            k = int(bad[0])
            raise InvalidArgument(f"rewards must be finite (no NaN or inf), found {v[k]} "
                                  f"in trajectory {int(traj[k])} at index {int(idx[k])}")
        self.rewards[need] = v
        self.known[need] = True


class Walk:
    """One run of a sampler's machine on trajectory ``s``: :meth:`ask` advances it.

    Subclasses keep the machine's arrays and set ``value`` and ``n_points`` when it finishes."""

    value: float = 0.0
    n_points: int = 0

    def __init__(self, s: int):
        self.s = s

    def ask(self, r: np.ndarray, known: np.ndarray):
        """Advance on the rewards ``r`` (read where ``known``): the (k,) int64 indices it needs next,
        or None when finished."""
        raise NotImplementedError


def drive(obs: Observed, walks: list) -> list:
    """Advance ``walks`` in lockstep until all finish, one ``source.values`` call per round; returns them."""
    live = list(walks)
    while live:
        request, still = [], []
        for w in live:
            idx = w.ask(obs.trajectory(w.s), obs.known_of(w.s))
            if idx is not None:
                request.append(obs.offsets[w.s] + idx)
                still.append(w)
        if request:
            obs.fetch(np.concatenate(request))
        live = still
    return walks


def observed(a) -> Observed:
    """The :class:`Observed` of validated arguments ``a``: its reward source, or its arrays (all known)."""
    if a.source is not None:
        return Observed(a.source)
    return Observed(rewards=a.ragged.rewards, offsets=a.ragged.offsets)


def results(walks: list, shape) -> tuple[np.ndarray, np.ndarray]:
    """(values, n_points) of finished walks, reshaped to ``shape``."""
    return (np.array([w.value for w in walks], np.float64).reshape(shape),
            np.array([w.n_points for w in walks], np.int64).reshape(shape))


# -- point sets known in advance ------------------------------------------------------------------

class _Pivots(Walk):
    """Asks its pivots once; valued by ``rule.composite`` (a rule without compiled kernels)."""

    def __init__(self, s, pivots, rule, dt, gamma):
        super().__init__(s)
        self.pivots, self.rule, self.dt, self.gamma, self.asked = pivots, rule, dt, gamma, False

    def ask(self, r, known):
        if not self.asked:
            self.asked = True
            return self.pivots
        self.value = float(self.rule.composite(r, self.pivots, self.pivots.shape[0], self.dt, self.gamma))
        self.n_points = self.pivots.shape[0]
        return None


def clip_schedule(pivots: np.ndarray, L: int) -> np.ndarray:
    """A schedule's pivots on a trajectory of length L: 0, the entries in (0, L-1), L-1."""
    inner = pivots[(pivots > 0) & (pivots < L - 1)]
    return np.concatenate([[0], inner, [L - 1] if L > 1 else []]).astype(np.int64)


def uniform_pivot_sets(lengths, hs):
    """The pivots of Uniform(h) for every h in ``hs`` and trajectory length: [(s, pivots)] in (h, s) order."""
    return [(s, uniform_pivots(int(L), h)) for h in hs for s, L in enumerate(lengths)]


def schedule_pivot_sets(lengths, pivots):
    """A schedule's pivots on every trajectory: [(s, pivots)]."""
    return [(s, clip_schedule(pivots, int(L))) for s, L in enumerate(lengths)]


def full_pivot_sets(lengths):
    return [(s, np.arange(int(L), dtype=np.int64)) for s, L in enumerate(lengths)]


def run(a, pivot_sets, kernel, shape=None):
    """A batch call of a sampler whose pivots are known in advance: ``pivot_sets(lengths) -> [(s,
    pivots)]``, ``kernel(rewards, offsets) -> (values, counts)`` its compiled form (None for a rule
    without compiled kernels).  Returns ``(values, counts)`` of shape ``shape`` (default (S,)).
    """
    if a.rule.code is not None and a.source is None:
        return kernel(a.ragged.rewards, a.ragged.offsets)
    obs = observed(a)
    shape = (len(obs),) if shape is None else shape
    sets = pivot_sets(obs.lengths)
    if a.rule.code is None:
        return results(drive(obs, [_Pivots(s, p, a.rule, a.dt, a.gamma) for s, p in sets]), shape)
    obs.fetch(np.concatenate([obs.offsets[s] + p for s, p in sets]))
    return kernel(obs.rewards, obs.offsets)


def generic_single(rewards, pivots, rule, dt, gamma):
    """(value, pivots) of a one-trajectory call on known ``pivots`` under a rule without compiled kernels."""
    return float(rule.composite(rewards, pivots, pivots.shape[0], dt, gamma)), pivots
