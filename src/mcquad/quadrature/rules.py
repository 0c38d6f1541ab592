"""The registry of quadrature rules.

A rule brings its own kernels for the uniform and the adaptive method and its
own point accounting (the pivots it observes), so a new rule (Simpson, ...)
plugs in with one :func:`register_rule` call and the public functions in
:mod:`mcquad.quadrature` stay unchanged.

Kernel contract.  The public functions validate everything first, so a rule's
callables receive only checked values: ``r`` a C-contiguous (L,) float32 or
float64 array (``L >= 1``, finite), ``rewards``/``offsets`` the concatenated
(sum L_s,) rewards and (S + 1,) int64 offsets of S trajectories, ``h`` an int
>= 1, ``tol`` a float >= 0, ``tols`` a (n_tol,) float64 array, ``dt > 0``,
``0 < gamma <= 1``, ``accept`` one of the rule's ``accept_modes`` and
``parallel`` a bool.  Arithmetic is float64 whatever the input dtype.

- ``uniform(r, h, dt, gamma) -> (value: float, pivots: (n,) int64)``
- ``uniform_many(rewards, offsets, h, dt, gamma, parallel) -> (values (S,) float64, n_points (S,) int64)``
- ``adaptive(r, tol, dt, gamma, accept) -> (value, pivots)``
- ``adaptive_many(rewards, offsets, tols, dt, gamma, accept, parallel)
  -> (values (n_tol, S) float64, n_points (n_tol, S) int64)``

``pivots`` are sorted, unique, include 0 and L - 1, and are every index the
rule looked at (DESIGN.md "Pivots and cost"); the ``*_many`` kernels return
``n_points == len(pivots)`` and values bitwise equal to the single kernels,
whether ``parallel`` or not.

For a lazy reward source (:mod:`.sources`) the adaptive method runs breadth
first in :mod:`.lazy`, and needs two more callables (the adaptive kernel's own
decisions, one interval at a time):

- ``points(i, j) -> list of int | None``: the indices evaluating ``[i, j]``
  observes (its split test's points), or None when ``[i, j]`` is a leaf whose
  value needs every sample in it (``j - i <= 1``: nothing new);
- ``split(r, i, j, t, dt, gamma) -> bool``: whether the adaptive kernel splits
  ``[i, j]`` at tolerance ``t``; it reads ``r`` only at ``i``, ``j`` and ``points(i, j)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import InvalidArgument


@dataclass(frozen=True)
class Rule:
    """One quadrature rule: its name, kernels (see the module docstring) and accept modes."""

    name: str
    uniform: Callable
    uniform_many: Callable
    adaptive: Callable
    adaptive_many: Callable
    accept_modes: tuple[str, ...] = ("fine", "coarse")
    description: str = ""
    split: Callable | None = None
    points: Callable | None = None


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
