"""Per-start methods: one quadrature function of :mod:`mcquad.quadrature` each.

- ``uniform`` (the paper's Algorithm 2), parameter ``h``;
- ``adaptive`` (the paper's Algorithm 1), parameter ``tol``, option ``accept``;
- ``global`` — global adaptive within ``max_points`` per trajectory (option ``tol``);
- ``causal`` — causal adaptive sampling, parameter ``tol`` (option ``min_step``);
- ``neighbour`` — global refinement by a neighbour-curvature indicator within ``max_points`` per
  trajectory, valued by neighbour cubics (option ``tol``).

Every one takes option ``rule`` (any registered quadrature rule, e.g. ``"simpson"``); ``neighbour``
also takes ``"cubic"``, its default.
"""

from __future__ import annotations

import numpy as np

from ... import quadrature as quad
from .. import schema
from .base import Method
from .registry import register_method

RULE = schema.choice(lambda: tuple(quad.RULES))
_TOL = schema.number(min=0.0, to_float=False)


def _uniform(ts, h, *, dt, gamma, **options):
    return quad.uniform_many(ts, h, dt=dt, gamma=gamma, **options)


def _adaptive(ts, tol, *, dt, gamma, **options):
    return quad.adaptive_many(ts, float(tol), dt=dt, gamma=gamma, **options)


def _global(ts, max_points, *, dt, gamma, **options):
    return quad.global_adaptive_many(ts, max_points=max_points, dt=dt, gamma=gamma, **options)  # validated there


def _causal(ts, tol, *, dt, gamma, **options):
    return quad.causal_many(ts, float(tol), dt=dt, gamma=gamma, **options)


def _neighbour(ts, max_points, *, dt, gamma, **options):
    return quad.neighbour_many(ts, max_points=max_points, dt=dt, gamma=gamma, **options)


def _powers_of_two(mean_length: float) -> list[int]:
    return [2 ** k for k in range(0, int(np.log2(max(float(mean_length), 2.0))) + 1)]


def _uniform_grid(mean_length, scale):
    hs = _powers_of_two(mean_length)
    return [({}, hs), ({"rule": "simpson"}, [h for h in hs if h >= 2])]


def _global_grid(mean_length, scale):
    L = max(float(mean_length), 2.0)
    ms = [m for m in (2 ** k + 1 for k in range(1, 13)) if m <= L]
    return [({}, ms), ({"rule": "simpson"}, ms)]


def _at_most(max_points, length):
    return int(max_points)


UNIFORM = register_method(Method("uniform", "h", schema.integer(min=1, integral_float=True), per_start=_uniform,
                                 options={"rule": RULE}, paper=True, auto_grid=_uniform_grid))
# No auto_grid: a tolerance test's stopping decision is a threshold on each trajectory's data, and a
# pilot cannot see how close unseen trajectories come to it (auto's module docstring, "Candidates").
ADAPTIVE = register_method(Method("adaptive", "tol", _TOL, per_start=_adaptive,
                                  options={"rule": RULE, "accept": schema.choice(("fine", "coarse"))},
                                  adaptive=True, paper=True))
GLOBAL = register_method(Method("global", "max_points", schema.integer(min=2, integral_float=True),
                                per_start=_global, options={"rule": RULE, "tol": _TOL}, adaptive=True,
                                auto_grid=_global_grid, most_points=_at_most))
CAUSAL = register_method(Method("causal", "tol", _TOL, per_start=_causal,
                                options={"rule": RULE, "min_step": schema.integer(min=1)}, adaptive=True))
NEIGHBOUR = register_method(Method("neighbour", "max_points", schema.integer(min=2, integral_float=True),
                                   per_start=_neighbour,
                                   options={"rule": schema.choice(lambda: ("cubic", *quad.RULES)), "tol": _TOL},
                                   adaptive=True, most_points=_at_most))
