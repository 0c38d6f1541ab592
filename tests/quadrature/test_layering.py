"""The quadrature layer stands alone: it imports nothing of mcquad above it, no private name across
its modules, and the primitives every rule shares have one home."""

from __future__ import annotations

import ast
from pathlib import Path

import mcquad.quadrature as q

PKG = Path(q.__file__).parent


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield 0, a.name, []


def test_quadrature_imports_only_itself_and_errors():
    for path in PKG.glob("*.py"):
        for level, module, names in _imports(path):
            if level == 2:  # from ..X import
                assert module == "errors", f"{path.name} imports mcquad.{module}"
            assert not module.startswith("mcquad") or module in ("mcquad.errors",), f"{path.name}: {module}"
            if level == 1:
                private = [n for n in names if n.startswith("_")]
                assert not private, f"{path.name} imports private names {private} from .{module}"


def test_shared_primitives_are_defined_once():
    for name in ("wr", "uniform_count", "push_value", "STACK", "use_parallel", "exact_trapezoid"):
        homes = [
            p.name
            for p in PKG.glob("*.py")
            if any(
                isinstance(n, (ast.FunctionDef, ast.Assign))
                and (
                    getattr(n, "name", None) in (name, "_" + name)
                    or any(getattr(t, "id", None) in (name, "_" + name) for t in getattr(n, "targets", []))
                )
                for n in ast.parse(p.read_text()).body
            )
        ]
        assert homes == ["kernels.py"], (name, homes)
    assert not any("RULE_CODES" in p.read_text() for p in PKG.glob("*.py"))
