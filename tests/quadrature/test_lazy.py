"""lazy.py, the ask/tell driver: one source call per round for every walk, each reward read once, the
source's outputs checked, and the point sets of the samplers whose pivots are known in advance."""

import numpy as np
import pytest

from mcquad import quadrature as q
from mcquad.errors import InvalidArgument
from mcquad.quadrature import lazy


class _Counting:
    """A lazy source over arrays that records each call's pairs."""

    def __init__(self, ts, out=None):
        self.ts, self.calls, self.out = ts, [], out
        self.lengths = np.array([len(t) for t in ts], np.int64)

    def values(self, traj, idx):
        self.calls.append(list(zip(traj.tolist(), idx.tolist())))
        v = np.array([self.ts[s][i] for s, i in zip(traj, idx)])
        return v if self.out is None else self.out(v)


class _Steps(lazy.Walk):
    """Asks for indices 0, 1, ..., k-1 one per round, then sums what it read."""

    def __init__(self, s, k):
        super().__init__(s)
        self.k, self.next = k, 0

    def ask(self, r, known):
        assert known[:self.next].all() and not known[self.next:].any()  # exactly what it asked for
        if self.next == self.k:
            self.value, self.n_points = float(r[:self.k].sum()), self.k
            return None
        self.next += 1
        return np.array([self.next - 1], np.int64)


def test_drive_makes_one_source_call_per_round_for_every_walk():
    ts = [np.arange(10.0), np.arange(4.0) * 10, np.ones(7)]
    src = _Counting(ts)
    walks = lazy.drive(lazy.Observed(src), [_Steps(0, 6), _Steps(1, 2), _Steps(2, 4)])
    assert len(src.calls) == 6  # the longest walk's rounds, not the sum of them
    assert src.calls[0] == [(0, 0), (1, 0), (2, 0)] and src.calls[-1] == [(0, 5)]
    values, counts = lazy.results(walks, (3,))
    assert values.tolist() == [15.0, 10.0, 4.0] and counts.tolist() == [6, 2, 4]


def test_fetch_reads_each_reward_once_at_its_pair():
    ts = [np.arange(5.0), np.arange(3.0) + 100]
    src = _Counting(ts)
    obs = lazy.Observed(src)
    obs.fetch(np.array([6, 1, 6, 0]))
    obs.fetch(np.array([1, 7, 6]))
    assert src.calls == [[(0, 0), (0, 1), (1, 1)], [(1, 2)]]
    assert obs.trajectory(1)[1:].tolist() == [101.0, 102.0] and np.isnan(obs.trajectory(1)[0])
    assert obs.known_of(0).tolist() == [True, True, False, False, False]


@pytest.mark.parametrize("out,message", [
    (lambda v: v[:-1], r"^the reward source returned shape \(2,\) for 3 requested rewards$"),
    (lambda v: np.where(v == 2.0, np.nan, v), r"^rewards must be finite \(no NaN or inf\), found nan in "
                                              r"trajectory 0 at index 2$")])
def test_what_a_source_returns_is_checked(out, message):
    obs = lazy.Observed(_Counting([np.arange(5.0)], out))
    with pytest.raises(InvalidArgument, match=message):
        obs.fetch(np.array([0, 2, 4]))


@pytest.mark.parametrize("L", [1, 2, 3, 10])
def test_clip_schedule_keeps_the_inner_pivots_and_both_ends(L):
    for p in ([], [0], [1, 2, 5, 9, 30], list(range(12))):
        got = lazy.clip_schedule(np.array(p, np.int64), L)
        assert got.dtype == np.int64 and got.tolist() == sorted({0, L - 1} | {x for x in p if 0 < x < L - 1})


def test_point_sets_known_in_advance():
    lengths = np.array([1, 6])
    assert [(s, p.tolist()) for s, p in lazy.uniform_pivot_sets(lengths, [2, 4])] == \
        [(0, [0]), (1, [0, 2, 4, 5]), (0, [0]), (1, [0, 4, 5])]
    assert [(s, p.tolist()) for s, p in lazy.full_pivot_sets(lengths)] == [(0, [0]), (1, list(range(6)))]
    assert [(s, p.tolist()) for s, p in lazy.schedule_pivot_sets(lengths, np.array([3, 9]))] == \
        [(0, [0]), (1, [0, 3, 5])]


def test_run_fetches_a_known_point_set_in_one_call():
    ts = [np.sin(np.arange(50) / 4.0), np.ones(3)]
    src = _Counting(ts)
    got = q.uniform_many_hs(src, [4, 16])
    assert len(src.calls) == 1 and len(set(src.calls[0])) == len(src.calls[0])
    assert np.array_equal(got.values, q.uniform_many_hs(ts, [4, 16]).values)
