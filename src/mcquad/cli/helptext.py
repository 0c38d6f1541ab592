"""Help text read from the registries, so that ``--help`` lists what the code accepts today.

A method or rule registered once (:mod:`mcquad.experiments.methods.registry`,
:func:`mcquad.quadrature.register_rule`) appears in every command's help without editing it.
"""

from __future__ import annotations


def method_names() -> list[str]:
    """The registered method names, in the registry's order."""
    from ..experiments.methods import METHODS

    return list(METHODS)


def method_parameters() -> str:
    """``"h for uniform, tol for adaptive, ..."``: each method's parameter, from the registry."""
    from ..experiments.methods import METHODS

    return ", ".join(f"{m.parameter} for {name}" for name, m in METHODS.items())


def rule_names() -> list[str]:
    """The registered quadrature rules (``trapezoid``, ``simpson`` and any registered since)."""
    from ..quadrature.rules import RULES

    return list(RULES)


def one_of(names) -> str:
    """``"a, b or c"``."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


def add_method_args(p, *, default: str, param_required: bool) -> None:
    """``--method``, ``--param`` and the method's options (``--rule``, ``--accept``, ``--option K=V``),
    one vocabulary for every command that runs a method, its help read from the registry."""
    from ..experiments.methods import METHODS

    p.add_argument("--method", default=default,
                   help=f"a registered method: {one_of(method_names())} (default: %(default)s), or an alias of "
                   "a method and one option value, e.g. adaptive-coarse, uniform-simpson")
    p.add_argument("--param", type=float, required=param_required, default=None,
                   help=f"the method's parameter: {method_parameters()}"
                   + "".join(f" ({n} default {m.default:g})" for n, m in METHODS.items() if m.default is not None))
    p.add_argument("--rule", default=None,
                   help=f"quadrature rule: {one_of(rule_names())} (default: trapezoid; neighbour: cubic)")
    p.add_argument("--accept", default=None,
                   help="adaptive only: value an accepted interval by its fine (two-halves) estimate or "
                   "its coarse one, fine or coarse (default: fine, as the paper's authors ran it)")
    options = "; ".join(f"{n}: {', '.join(m.options)}" for n, m in METHODS.items() if m.options)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help=f"any other option of the method, repeatable, VALUE read as JSON when it parses ({options}) "
                   "(default: none)")


def method_options(args) -> dict:
    """The options ``--rule``, ``--accept`` and ``--option`` give (:func:`add_method_args`)."""
    from .common import parse_kwargs

    options = {k: v for k, v in (("rule", args.rule), ("accept", args.accept)) if v is not None}
    return {**parse_kwargs(args.option, "--option"), **options}
