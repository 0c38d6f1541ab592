"""The quadrature layer stands alone: it imports nothing of mcquad above it, no private name across
its modules, and the primitives every rule shares have one home; and no function body anywhere in
src/ is a copy of another under a different name."""

from __future__ import annotations

import ast
from collections import defaultdict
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


# -- no copied body ------------------------------------------------------------------------------

SRC = PKG.parent
MIN_NODES = 20  # below this a body is a one-liner (``return len(self.x)``): alike by nature, not copied
# The slow references restate the kernels' expressions in the same order on purpose: their results
# are compared bitwise (mcquad.testing.reference's docstring).
NOT_COPIES = {"testing/reference.py"}


class _Normalise(ast.NodeTransformer):
    """Names and argument names numbered by first appearance, annotations dropped: a body renamed
    throughout reads the same; attributes, constants and structure still count."""

    def __init__(self):
        self.names: dict[str, str] = {}

    def _name(self, x: str) -> str:
        return self.names.setdefault(x, f"v{len(self.names)}")

    def visit_Name(self, node):
        return ast.copy_location(ast.Name(id=self._name(node.id), ctx=node.ctx), node)

    def visit_arg(self, node):
        return ast.copy_location(ast.arg(arg=self._name(node.arg)), node)


def _body(fn) -> tuple[str, int]:
    """(normalised dump, node count) of ``fn``'s body without its docstring, arguments included."""
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    norm = _Normalise()
    tree = ast.Module(body=[norm.visit(fn.args)] + [norm.visit(s) for s in body], type_ignores=[])  # type: ignore[list-item]
    return ast.dump(tree, annotate_fields=False), sum(1 for _ in ast.walk(tree))


def copied_bodies(files: dict[str, str], min_nodes: int = MIN_NODES) -> list[list[tuple[str, str]]]:
    """Groups of ``(file, function)`` whose normalised bodies are equal, from ``{name: source}``."""
    groups = defaultdict(list)
    for name, text in files.items():
        for fn in ast.walk(ast.parse(text)):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                key, size = _body(fn)
                if size >= min_nodes:
                    groups[key].append((name, fn.name))
    return [g for g in groups.values() if len(g) > 1]


def test_no_function_body_in_src_is_a_copy_of_another():
    files = {str(p.relative_to(SRC)): p.read_text() for p in sorted(SRC.rglob("*.py"))
             if str(p.relative_to(SRC)) not in NOT_COPIES}
    assert len(files) > 50
    assert copied_bodies(files) == []


def test_a_copy_under_another_name_is_found():
    original = """
def weight_of(r, i, dt, gamma):
    w = gamma ** (i * dt)
    return w * float(r[i]) if i >= 0 else 0.0
"""
    renamed = """
def other_name(rewards, k, step, discount):
    weight = discount ** (k * step)
    return weight * float(rewards[k]) if k >= 0 else 0.0
"""
    changed = renamed.replace("k >= 0", "k > 0")
    assert copied_bodies({"a.py": original, "b.py": renamed}) == [[("a.py", "weight_of"), ("b.py", "other_name")]]
    assert copied_bodies({"a.py": original, "b.py": changed}) == []
