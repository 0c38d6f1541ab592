"""Help text read from the registries, so that ``--help`` lists what the code accepts today.

A method or rule registered once (:mod:`mcquad.experiments.methods.registry`,
:func:`mcquad.quadrature.register_rule`) appears in every command's help without editing it.
"""

from __future__ import annotations


def method_names(*, per_start_only: bool = False) -> list[str]:
    """The registered method names, in the registry's order (``per_start_only``: those that need no budget)."""
    from ..experiments.methods import METHODS

    return [name for name, m in METHODS.items() if not per_start_only or m.per_start is not None]


def method_parameters(*, per_start_only: bool = False) -> str:
    """``"h for uniform, tol for adaptive, ..."``: each method's parameter, from the registry."""
    from ..experiments.methods import METHODS

    return ", ".join(f"{m.parameter} for {name}" for name, m in METHODS.items()
                     if not per_start_only or m.per_start is not None)


def rule_names() -> list[str]:
    """The registered quadrature rules (``trapezoid``, ``simpson`` and any registered since)."""
    from ..quadrature.rules import RULES

    return list(RULES)


def one_of(names) -> str:
    """``"a, b or c"``."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
