"""Sweep methods: the paper's and the new ones, in one registry (:mod:`.registry`).

- :mod:`.base` — :class:`Method` (what a method declares) and :class:`MethodResult`;
- :mod:`.per_start` — uniform, adaptive, global, causal (one quadrature function each);
- :mod:`.pilots` — what the budget-aware methods share (pilots, spending the rest of a budget);
- :mod:`.shared`, :mod:`.mlmc`, :mod:`.auto`, :mod:`.corrected` — the budget-aware methods;
- :mod:`.registry` — ``METHODS`` and :func:`get_method`.
"""

from .base import Method, MethodResult
from .registry import METHODS, get_method

__all__ = ["Method", "MethodResult", "METHODS", "get_method"]
