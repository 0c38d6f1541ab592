"""Quadrature of reward trajectories from a subset of their samples (DESIGN.md "Semantics").

Pure functions over arrays: no I/O, environments or plots.

- :func:`full` — the ground-truth return G (trapezoid over every sample).
- :func:`uniform` — Uniform(h), Algorithm 2; :func:`adaptive` — Adaptive(tol), Algorithm 1.
  Both return a :class:`QuadResult` NamedTuple (``value``, ``n_points``, ``pivots``).
- :func:`full_many`, :func:`uniform_many`, :func:`adaptive_many` and the sweep
  forms :func:`uniform_many_hs`, :func:`adaptive_many_tols` — compiled batch
  versions over a TrajectorySet or a sequence of 1-D arrays, returning
  a :class:`Batch` NamedTuple ``(values, n_points)`` of arrays bitwise equal to the single versions.
- :func:`h_hat` — Eq. 16, the mean step implied by adaptive point counts.
- :func:`neighbour` / :func:`neighbour_many` — global refinement by a neighbour curvature indicator, valued
  by neighbour cubics (:mod:`.neighbour`), with a point budget and/or a tolerance.
- :data:`RULES` / :func:`register_rule` — pluggable rules (``"trapezoid"`` built in).
- :func:`mcquad.quadrature.validate.validate` — every argument check, in one function.
- :class:`RewardSource`, :class:`ArraySource`, :class:`CallbackSource` — where the
  ``*_many`` functions read rewards; against a lazy source they evaluate only
  the points they charge (:mod:`.sources`, :mod:`.lazy`).

Example::

    import numpy as np
    from mcquad import quadrature as q
    r = np.sin(np.linspace(0, 3, 5001))
    q.full(r)                          # ground truth
    res = q.adaptive(r, 1e-3)          # res.value, res.n_points, res.pivots
    q.uniform(r, 64).n_points
"""

from .results import Batch, QuadResult
from .core import (adaptive, adaptive_many, adaptive_many_tols, full, full_many, h_hat, uniform,
                   uniform_many, uniform_many_hs)
from .rules import RULES, Rule, get_rule, register_rule
from . import compiled as _compiled  # noqa: F401,E402  (registers the "trapezoid" and "simpson" rules)
from .causal import causal, causal_many
from .global_adaptive import global_adaptive, global_adaptive_many
from .schedule import fixed, fixed_many
from .neighbour import neighbour, neighbour_many
from .sources import ArraySource, CallbackSource, RewardSource

__all__ = ["QuadResult", "Batch", "full", "uniform", "adaptive", "full_many", "uniform_many", "adaptive_many",
           "uniform_many_hs", "adaptive_many_tols", "h_hat", "RULES", "Rule", "register_rule", "get_rule",
           "global_adaptive", "global_adaptive_many", "causal", "causal_many", "fixed", "fixed_many",
           "neighbour", "neighbour_many", "RewardSource", "ArraySource", "CallbackSource"]
