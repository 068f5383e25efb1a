"""The layer rules of docs/architecture.md, checked on the source: dependencies point one
way, and no module imports another module's private (``_underscore``) names."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]  # the checkout, also when knotplan is installed
ROOT = REPO / "knotplan"
#: Layer of each subpackage; a module may import only from its own layer or lower ones.
RANK = {
    "errors": 0,
    "limits": 0,
    "inputs": 0.5,  # the input layer: errors and limits only
    "files": 0.5,  # atomic outputs: errors only
    "core": 1,
    "knots": 2,
    "planning": 3,
    "catalogue": 4,
    "geometry": 4,
    "io": 5,
    "sim": 6,
    "cli": 7,
    "__init__": 8,
}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path):
    """(imported module, imported names) of every import in the file, nested ones too."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__") or "knotplan"
        yield name, path


def test_dependencies_point_one_way() -> None:
    bad = []
    for name, path in _modules():
        own = _layer(name) if name != "knotplan" else "__init__"
        for module, _names in _imports(path):
            if not module.startswith("knotplan.") or module.startswith("knotplan.catalog."):
                continue
            other = _layer(module)
            if other == own:
                continue
            if RANK[other] >= RANK[own]:
                bad.append(f"{name} imports {module}")
    assert not bad, bad


def test_no_private_names_across_modules() -> None:
    bad = []
    for name, path in _modules():
        for module, names in _imports(path):
            if module.startswith("knotplan") and module != name:
                bad += [f"{name} imports {module}.{n}" for n in names if n.startswith("_")]
    assert not bad, bad


def test_every_package_is_installed() -> None:
    """``pip install .`` ships every subpackage: pyproject's explicit package list is complete."""
    import tomllib

    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    listed = set(pyproject["tool"]["setuptools"]["packages"])
    found = {".".join(p.relative_to(ROOT.parent).parent.parts) for p in ROOT.rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
