"""The registry of methods: every method a sweep spec, ``mcquad estimate`` and ``mcquad evaluate`` can name.

A method registers itself from its own module, ``NAME = register_method(Method(...))``, as a rule
does with :func:`mcquad.quadrature.register_rule`; importing the module is all it takes (the
built-in ones are imported by this package's ``__init__``).  A method is a name plus options
(``rule``, ``accept``, ...); a hyphenated name such as ``adaptive-coarse`` or ``uniform-simpson``
is an alias of a name and one option, resolved here only (:func:`resolve`).  No method module is
imported here, so method modules may import this one without a cycle.
"""

from __future__ import annotations

from collections.abc import Mapping

from ...errors import InvalidArgument
from .base import Method

METHODS: dict[str, Method] = {}  # name -> Method, in registration order


def register_method(method: Method) -> Method:
    """Add ``method`` to the registry under ``method.name`` and return it.

    A per-start method that declares an ``auto_grid`` becomes one of ``auto``'s candidates, and
    one that ``corrected`` can correct.  Registering a name twice replaces the first (a module
    imported afresh).  Registered names win over aliases.

    Example::

        GEOMETRIC = register_method(Method("geometric", "n", schema.integer(min=2), per_start=geometric_many))
    """
    if not isinstance(method, Method):
        raise InvalidArgument(f"register_method takes a Method, got {type(method).__name__}")
    METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    """The registered method called ``name`` (InvalidArgument listing the known ones otherwise)."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise InvalidArgument(f"unknown method {name!r}; known: {', '.join(METHODS)}") from None


def per_start_methods() -> tuple[Method, ...]:
    """The registered per-start methods, in registration order (``auto``'s and ``corrected``'s choices)."""
    return tuple(m for m in METHODS.values() if m.kind == "per_start")


def resolve(name: str, options: Mapping | None = None, where: str = "method") -> tuple[Method, dict]:
    """``(method, options)`` for a method as written: a registered name, or an alias ``name-value``.

    An alias names a registered method and the value of one of its options, told by the option's
    own check: ``adaptive-coarse`` is ``adaptive`` with ``accept="coarse"``, ``uniform-simpson`` is
    ``uniform`` with ``rule="simpson"``, ``corrected-global`` is ``corrected`` with
    ``base="global"``.  ``options`` are checked against the method's declared ones (each with its
    check) and override nothing the alias sets.  ``where`` names the argument in errors.

    >>> resolve("adaptive-coarse")[1]
    {'accept': 'coarse'}
    """
    options = dict(options or {})
    if not isinstance(name, str):
        raise InvalidArgument(f"{where} must be a method name, got {name!r}")
    method, alias = METHODS.get(name), {}
    if method is None:
        for i in reversed([i for i, c in enumerate(name) if c == "-"]):
            base = METHODS.get(name[:i])
            alias = _alias_option(base, name[i + 1:]) if base is not None else {}
            if alias:
                method = base
                break
        else:
            method = get_method(name)  # raises: neither a name nor an alias
    for k, v in alias.items():
        if k in options and options[k] != v:
            raise InvalidArgument(f"{where} {name!r} sets {k}={v!r}, and the options give {k}={options[k]!r}")
    options.update(alias)
    for k, v in options.items():
        if k not in method.options:
            takes = ", ".join(method.options) or "no options"
            raise InvalidArgument(f"option {k!r} does not apply to method {method.name!r} (it takes {takes})")
        options[k] = method.options[k](v, f"{where} {method.name}'s option {k}")
    return method, options


def _alias_option(method: Method, value: str) -> dict:
    """``{option: value}`` for the one option of ``method`` whose check accepts the string ``value``."""
    fits = []
    for k, check in method.options.items():
        try:
            check(value, k)
        except InvalidArgument:
            continue
        fits.append(k)
    return {fits[0]: value} if len(fits) == 1 else {}
