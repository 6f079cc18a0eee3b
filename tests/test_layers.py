"""The package's layers import only the layers below them (the design table of the README)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lidarinspect

PACKAGE = Path(lidarinspect.__file__).parent
#: layer -> the layers of ours it may import (itself always allowed)
ALLOWED = {
    "core": set(),
    "io": {"core"},
    "preprocess": {"core"},
    "sim": {"core", "io"},
    "data": {"core", "io", "preprocess"},
    "models": {"core"},
    "train": {"core", "io", "preprocess", "data", "models"},
    "deploy": {"core", "models"},
    "segment": {"core", "io", "preprocess", "models", "deploy"},
    "inspect": {"core", "io", "preprocess", "models", "deploy", "segment"},
    "progress": {"core", "io", "preprocess", "models", "deploy", "segment"},
}
TOP = {"viewer", "service", "cli"}  # may import anything; nothing imports them


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else ""


def _imports(path: Path) -> set[str]:
    """The first-level subpackages of lidarinspect that ``path`` imports (relative or absolute)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    depth = len(path.relative_to(PACKAGE).parts) - 1  # folders below the package root
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level <= depth:
                    continue  # stays inside its own layer
                up = node.level - 1 - depth  # 0: from the package root
                if up > 0:
                    continue
                names = (node.module.split(".")[0],) if node.module else tuple(a.name for a in node.names)
                found.update(names)
            elif node.module and node.module.split(".")[0] == "lidarinspect":
                parts = node.module.split(".")
                found.update([parts[1]] if len(parts) > 1 else [a.name for a in node.names])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "lidarinspect" and len(parts) > 1:
                    found.add(parts[1])
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if _layer(p))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_imports_only_lower_layers(path: Path) -> None:
    layer = _layer(path)
    layers = set(ALLOWED) | TOP
    assert layer in layers, f"{layer} is not a layer of the design table; add it to ALLOWED"
    if layer in TOP:
        return  # the top layers may import anything (and nothing may import them: see ALLOWED)
    used = {name for name in _imports(path) if name in layers} - {layer}
    assert used <= ALLOWED[layer], f"{path.relative_to(PACKAGE)} ({layer}) imports {sorted(used - ALLOWED[layer])}"


def test_the_checker_sees_relative_and_absolute_imports() -> None:
    assert "core" in _imports(PACKAGE / "data" / "blocks.py")  # from ..core.errors import ...
    assert "models" in _imports(PACKAGE / "train" / "loop.py")
    assert "train" in _imports(PACKAGE / "cli" / "train_cmd.py")  # a lazy import inside a function
