"""The dependency rule of the README: imports point down, function bodies and type-only imports included.

Every ``import pickeval.X`` / ``from pickeval.X import ...`` anywhere in a module (top level, inside a
function, under ``TYPE_CHECKING``) is an edge from the module's layer to X's layer. An edge is allowed
when the rule below (closed transitively) permits it; any other edge is an upward or sideways
dependency, and the test names the file and line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import pickeval

PACKAGE = Path(pickeval.__file__).parent

BOTTOM = {"_version", "errors", "config", "engine", "schemas"}
# What each layer may import directly (the rest follows transitively). The same table is in the README.
RULE: dict[str, set[str]] = {
    "_version": set(),
    "errors": set(),
    "config": {"errors"},
    "engine": {"errors"},
    "schemas": {"errors"},
    "lake": {"schemas", "config", "engine"},
    "logs": {"schemas", "config", "engine"},
    "sim": {"schemas", "config", "engine"},
    "ingest": {"logs", "lake"},
    "features": {"lake"},
    "splits": {"lake"},
    "sql": {"lake", "features"},
    "metrics": {"schemas"},
    "models": {"features", "splits", "metrics", "lake"},
    "evaluate": {"models", "splits", "metrics", "sql"},
    "reports": {"evaluate"},
    "reeval": {"evaluate", "reports"},
    "loop": {"sim", "models"},  # the closed loop: a model as the cell's picker
    # the main job, as a function: every layer below the CLI
    "demo": {"reeval", "ingest", "sim", "logs", "loop"},
    "cli": {"demo"},
    "pickeval": {"cli"},  # the package's __init__: the library face, imported lazily
}


def _closure(layer: str) -> set[str]:
    """Every layer ``layer`` may import: its rule, theirs, and so on; every layer above the bottom one
    may import the bottom."""
    seen: set[str] = set() if layer in BOTTOM else set(BOTTOM)
    todo = [layer, *seen]
    while todo:
        for below in RULE[todo.pop()]:
            if below not in seen and below != layer:
                seen.add(below)
                todo.append(below)
    return seen


def _layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "pickeval"


def _edges(path: Path) -> list[tuple[str, int]]:
    """Every pickeval layer that ``path`` imports, with the line."""
    edges: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            edges += [(_layer_of(a.name), node.lineno) for a in node.names if a.name.startswith("pickeval")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "pickeval":  # from pickeval import config: the submodule named
                edges += [(a.name if a.name in RULE else "pickeval", node.lineno) for a in node.names]
            elif node.module.startswith("pickeval."):
                edges.append((_layer_of(node.module), node.lineno))
    return edges


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_layer_is_in_the_rule() -> None:
    layers = {
        _layer_of(".".join(("pickeval", *p.relative_to(PACKAGE).with_suffix("").parts))) for p in _modules()
    }
    layers = {layer if layer != "__init__" else "pickeval" for layer in layers}
    assert layers <= set(RULE), f"layers missing from the rule: {sorted(layers - set(RULE))}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path) -> None:
    relative = path.relative_to(PACKAGE)
    layer = relative.parts[0].removesuffix(".py") if len(relative.parts) > 1 else relative.stem
    layer = "pickeval" if layer == "__init__" else layer
    allowed = _closure(layer) | {layer}
    upward = [
        f"{relative}:{line} imports pickeval.{target}"
        for target, line in _edges(path)
        if target not in allowed
    ]
    assert not upward, f"{layer} may import {sorted(allowed)}; upward: {upward}"


def test_the_rule_catches_a_hidden_upward_import(tmp_path: Path) -> None:
    """A function-local import of a higher layer is an edge like any other."""
    module = tmp_path / "hidden.py"
    module.write_text("def f() -> None:\n    from pickeval.evaluate.run import evaluate_models\n")
    assert ("evaluate", 2) in _edges(module)
    assert "evaluate" not in _closure("models")
