"""Samplers of other libraries, run as sweep methods for comparison (``peer=True``).

- ``learner1d`` — python-adaptive's ``Learner1D`` with its curvature loss on the reward grid
  (:mod:`mcquad.peers.learner1d`), parameter ``max_points`` (distinct indices per trajectory).
"""

from __future__ import annotations

from .. import schema
from .base import Method
from .registry import register_method


def _learner1d(ts, max_points, *, dt, gamma, **options):
    from ...peers.learner1d import learner1d_many  # python-adaptive: the optional `adaptive` extra

    return learner1d_many(ts, int(max_points), dt=dt, gamma=gamma)


LEARNER1D = register_method(Method("learner1d", "max_points", schema.integer(min=2, integral_float=True),
                                   per_start=_learner1d, adaptive=True, peer=True,
                                   most_points=lambda max_points, length: int(max_points)))
