"""mcquad's imports point down only: no import cycle among its modules, and no module imports one of a
higher layer (docs/DESIGN.md, "Layers").  The quadrature layer's own rules are in
tests/quadrature/test_layering.py.

The rule, read from the source with ``ast`` (nothing is imported):

- every ``import``/``from ... import`` of an mcquad module counts, at module level and inside functions
  alike: a function-level import is lazy (it defers an optional dependency or a heavy module), never a
  way to import upward or round a cycle;
- ``from P import n`` is an edge to the module ``P.n`` when that is a module, else to ``P``; a parent
  package's ``__init__`` that Python runs on the way is not an edge (``mcquad/__init__.py`` is the
  public facade, a layer of its own just above ``evaluate``);
- a module belongs to the layer of the longest prefix that names it in ``LAYERS``; imports within a
  layer are free (the cycle check still applies), imports to a lower layer are free, imports to a
  higher layer fail.
"""

from __future__ import annotations

import ast
from pathlib import Path

import mcquad

SRC = Path(mcquad.__file__).parent

# Lowest first.  Each entry: the module prefixes of one layer.
LAYERS: list[tuple[str, ...]] = [
    ("mcquad.errors", "mcquad.memory", "mcquad.testing", "mcquad.version"),
    ("mcquad.quadrature",),
    ("mcquad.estimator", "mcquad.values"),  # values: the return and the integral conventions
    # running jobs and writing outputs: used by trajectories, envs and collection alike
    ("mcquad.progress", "mcquad.outputs", "mcquad.provenance", "mcquad.cluster", "mcquad.engines"),
    ("mcquad.trajectories",),
    ("mcquad.policies",),
    ("mcquad.envs",),  # envs run any policy: the Gymnasium adapter resolves policy specs
    ("mcquad.collect", "mcquad.smoothing", "mcquad.reward_files", "mcquad.minari_io", "mcquad.plotting"),
    ("mcquad.peers",),
    # the methods and their option schema stand below evaluate, which chooses among them
    ("mcquad.experiments.methods", "mcquad.experiments.schema"),
    ("mcquad.evaluate",),
    ("mcquad",),  # the package's __init__: the public names
    ("mcquad.experiments",),
    ("mcquad.dau",),
    ("mcquad.cli", "mcquad.__main__"),
]


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = ("mcquad",) + path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _edges(name: str, path: Path) -> set[str]:
    """The mcquad modules ``name`` imports anywhere in its file."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        out |= {t for t in targets if t in MODULES and t != name}
    return out


GRAPH = {name: _edges(name, path) for name, path in MODULES.items()}


def _layer(name: str) -> int:
    best = max((p for layer in LAYERS for p in layer if name == p or name.startswith(p + ".")), key=len)
    return next(i for i, layer in enumerate(LAYERS) if best in layer)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]`` of ``graph``, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(n):
        state[n] = 1
        path.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return path[path.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        path.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_walk_sees_the_package():
    assert len(MODULES) > 50 and "mcquad.quadrature.kernels" in MODULES
    assert "mcquad.quadrature.sources" in GRAPH["mcquad.evaluate"]  # a function-level import
    assert "mcquad.quadrature" in GRAPH["mcquad.experiments.runner"]  # from .. import quadrature as quad


def test_every_module_has_a_layer():
    for name in MODULES:
        _layer(name)  # raises if no prefix names it


def test_no_import_cycle():
    cycle = _cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_imports_point_down_only():
    upward = [
        f"{a} (layer {_layer(a)}) imports {b} (layer {_layer(b)})"
        for a, targets in sorted(GRAPH.items())
        for b in sorted(targets)
        if _layer(b) > _layer(a)
    ]
    assert not upward, "\n".join(upward)


def test_shipped_policies_import_nothing_above_them_by_name():
    # policies.load imports each built-in policy's module from a string, which the AST walk above
    # cannot see: those modules must be the policies layer's own
    from mcquad.policies import _BUILTIN

    for name, target in _BUILTIN.items():
        module = target.split(":")[0]
        assert module.startswith("mcquad.policies."), (name, target)
