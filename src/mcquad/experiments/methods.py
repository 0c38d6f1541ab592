"""Methods a sweep can run, by name.

A *per-start* method maps a TrajectorySet and one parameter value to a fixed
(return estimate, cost) per start state; the budgeted trials then resample
that table (:func:`mcquad.estimator.budgeted_trials`).  A *budget-aware*
method (one that spends part of the budget on a pilot, say) instead runs the
trials itself: ``trials(ts, param, budget, generators, **options) -> Trials``.
New methods register with :func:`register_method`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .. import quadrature as quad
from ..errors import InvalidArgument


@dataclass(frozen=True)
class Method:
    """A sweep method.

    name : registry name.
    param : name of its parameter (``"h"``, ``"tol"``, ...), for tables and plots.
    per_start : ``(ts, value, *, dt, gamma, **options) -> (values (S,), costs (S,))`` or None.
    trials : ``(ts, value, budget, generators, *, dt, gamma, **options) -> Trials`` or None.
    """

    name: str
    param: str
    per_start: Callable | None = None
    trials: Callable | None = None


METHODS: dict[str, Method] = {}


def register_method(method: Method) -> Method:
    if (method.per_start is None) == (method.trials is None):
        raise ValueError("a method gives exactly one of per_start and trials")
    METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise InvalidArgument(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}") from None


def _uniform(ts, h, *, dt, gamma, **options):
    return quad.uniform_many(ts, h, dt=dt, gamma=gamma, **options)


def _adaptive(ts, tol, *, dt, gamma, **options):
    return quad.adaptive_many(ts, float(tol), dt=dt, gamma=gamma, **options)


register_method(Method("uniform", "h", per_start=_uniform))
register_method(Method("adaptive", "tol", per_start=_adaptive))

from . import methods_extra as _methods_extra  # noqa: E402,F401  (registers global, causal, shared, auto)


def _learner1d(ts, max_points, *, dt, gamma, **options):
    from ..peers.learner1d import learner1d_many  # python-adaptive: an optional dependency

    return learner1d_many(ts, int(max_points), dt=dt, gamma=gamma)


# python-adaptive's Learner1D (curvature loss) on the reward grid: a peer, not an mcquad sampler.
register_method(Method("learner1d", "max_points", per_start=_learner1d))
