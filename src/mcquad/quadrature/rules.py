"""The registry of quadrature rules, and what a rule supplies.

A rule is a local estimate on index intervals of one trajectory: its value, its
error estimate and its cost (the points it observes).  Every sampler (uniform,
adaptive, global, causal, fixed) is written once in terms of these pieces, so
a rule registered with :func:`register_rule` works in all of them.

Callables receive only checked values (the public functions validate first):
``r`` an (L,) float32/float64 array, indices ``0 <= i < j < L`` (ints),
``dt > 0``, ``0 < gamma <= 1``, ``t >= 0``; arithmetic is float64 on the weighted
rewards ``w_k r_k`` (:func:`.kernels.wr`).  They may be plain Python or
Numba-compiled functions (then callable from Python too).

- ``composite(r, piv, n, dt, gamma) -> float``: the rule over the first ``n`` of
  the sorted pivots ``piv`` (uniform, fixed and causal values).
- Adaptive (bisection of [0, L-1]): ``points(i, j)`` lists the indices inside
  ``(i, j)`` that testing ``[i, j]`` observes, or None when ``[i, j]`` is a leaf
  (then every sample in it is observed and its value is the exact trapezoid,
  :func:`.kernels.exact_trapezoid`); ``split(r, i, j, t, dt, gamma) -> bool``
  the test at tolerance ``t`` (halves get ``t/2``; ``t == 0`` must split);
  ``accepted(r, i, j, dt, gamma, mode) -> float`` the value of an interval
  that is not split, ``mode`` the index of the accept mode in ``accept_modes``.
- Global (a heap of nodes by error): ``root_points(L)`` the indices observed
  with 0 and L-1 before the root is evaluated; ``node_points(i, j)`` those that
  evaluating node ``[i, j]`` observes (its cost); ``node(r, i, j, dt, gamma,
  record, piv, n) -> (value, error, exact)`` (an exact node has every sample
  observed; when ``record``, it writes ``node_points`` into ``piv[n:]``);
  ``coarse(r, i, j, dt, gamma)`` a node's value from what is observed before
  it is evaluated; ``min_points`` the fewest points a run may be given.
- Causal (step-size control): ``order`` p and ``error_constant`` C of the local
  error model (error of a panel of H seconds ~ ``(panel H)^(p+1) |f^(p)| / C``),
  ``panel`` the steps per panel (the step changes only after a whole panel).

Rules compiled into the batch kernels carry a ``code`` (:mod:`.compiled`) and
their fast ``uniform``/``adaptive`` single-trajectory kernels; a rule with
``code=None`` runs the samplers' state machines as plain Python with these
pieces (:func:`.bisection.python_machine`, :func:`.global_adaptive.python_machine`):
the same decisions, so the same pivots and counts, and the compiled rules'
values bitwise when given their pieces; it is for trying a rule, not for speed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..errors import InvalidArgument


@dataclass(frozen=True)
class Rule:
    """One quadrature rule: its name, its local pieces (see the module docstring) and accept modes."""

    name: str
    composite: Callable
    split: Callable
    points: Callable
    accepted: Callable
    node: Callable
    node_points: Callable
    root_points: Callable
    coarse: Callable
    order: int
    error_constant: float
    panel: int = 1
    min_points: int = 2
    accept_modes: tuple[str, ...] = ("fine", "coarse")
    description: str = ""
    code: int | None = None
    uniform: Callable | None = None
    adaptive: Callable | None = None


RULES: dict[str, Rule] = {}


def register_rule(rule: Rule, *, replace: bool = False) -> Rule:
    """Add ``rule`` to :data:`RULES` under ``rule.name`` (``replace=True`` to override one)."""
    if not isinstance(rule, Rule):
        raise InvalidArgument(f"rule must be a Rule, got {type(rule).__name__}")
    if rule.name in RULES and not replace:
        raise InvalidArgument(f"rule {rule.name!r} is already registered (pass replace=True to override it)")
    RULES[rule.name] = rule
    return rule


def get_rule(name) -> Rule:
    """The registered rule called ``name``; an unknown name raises InvalidArgument listing the valid ones."""
    if isinstance(name, Rule):
        return name
    try:
        return RULES[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(k) for k in sorted(RULES))
        raise InvalidArgument(f"unknown rule {name!r} (valid: {valid})") from None
