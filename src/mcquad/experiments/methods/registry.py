"""The registry of sweep methods: every method a spec can name, listed once, here.

To add a method, write one module beside this one defining a :class:`~.base.Method`
(see :mod:`.per_start` for per-start methods, :mod:`.shared` for a budget-aware one),
import it below and add it to ``PER_START`` or ``BUDGETED``.  A per-start method that
declares an ``auto_grid`` becomes one of ``auto``'s candidates too.
"""

from __future__ import annotations

from ...errors import InvalidArgument
from .auto import auto_method
from .base import Method
from .corrected import corrected_method
from .mlmc import MLMC
from .peers import LEARNER1D
from .per_start import ADAPTIVE, CAUSAL, GLOBAL, NEIGHBOUR, UNIFORM
from .shared import SHARED

PER_START: tuple[Method, ...] = (UNIFORM, ADAPTIVE, GLOBAL, CAUSAL, NEIGHBOUR, LEARNER1D)
BUDGETED: tuple[Method, ...] = (SHARED, MLMC, auto_method(PER_START, uniform=UNIFORM, global_=GLOBAL),
                                corrected_method(PER_START))


def _index(methods) -> dict[str, Method]:
    out = {}
    for m in methods:
        if m.name in out:
            raise ValueError(f"two methods are called {m.name!r}")
        out[m.name] = m
    return out


METHODS: dict[str, Method] = _index(PER_START + BUDGETED)


def get_method(name: str) -> Method:
    """The registered method called ``name`` (InvalidArgument listing the known ones otherwise)."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise InvalidArgument(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}") from None
