"""Methods: the paper's and the new ones, in one registry (:mod:`.registry`).

- :mod:`.base` — :class:`Method` (what a method declares) and :class:`MethodResult`;
- :mod:`.registry` — ``METHODS``, :func:`register_method`, :func:`get_method` and :func:`resolve`
  (a name plus options; aliases such as ``adaptive-coarse``);
- :mod:`.per_start` — uniform, adaptive, global, causal, neighbour (one quadrature function each);
  :mod:`.peers` — learner1d;
- :mod:`.pilots` — what the budget-aware methods share (pilots, spending the rest of a budget);
- :mod:`.shared`, :mod:`.mlmc`, :mod:`.auto`, :mod:`.corrected` — the budget-aware methods.

Each method module registers its methods when imported; the imports below, in this order, are the
built-in methods' order in listings and help.
"""

from . import per_start, peers, shared, mlmc, auto, corrected  # noqa: F401  (each registers its methods)
from .base import Method, MethodResult
from .registry import METHODS, get_method, register_method, resolve

__all__ = ["Method", "MethodResult", "METHODS", "get_method", "register_method", "resolve"]
