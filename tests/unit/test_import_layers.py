"""The package's imports go one way: commands over the engine, the engine over the passes and the Blender adapters
(``blend/``), both of those over the shared model types; nothing imports upwards (README "Layout")."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "overlap_cli"

# part of the package -> the parts it must not import (directly)
FORBIDDEN = {
    "model": {"passes", "blend", "config", "chains", "pipeline", "engine", "commands", "cli", "worker", "addon"},
    "passes": {"blend", "config", "chains", "pipeline", "engine", "commands", "cli", "worker", "addon"},
    "blend": {"passes", "config", "chains", "pipeline", "engine", "commands", "cli", "worker", "addon"},
    "engine": {"commands", "cli", "worker", "addon"},
    "commands": {"cli", "worker", "addon"},
}


def part(module: str) -> str:
    """The top-level part of the package a module is in (``overlap_cli.blend.rig`` -> ``blend``)."""
    names = module.split(".")
    return names[1] if len(names) > 1 else ""


def imports(path: Path) -> set[str]:
    """The overlap_cli modules (or names in them) the file at ``path`` imports, absolute."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            target = ".".join(base + [node.module] if node.module else base)
            out.update([target] if node.module else [f"{target}.{a.name}" for a in node.names])
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {t for t in out if t.startswith("overlap_cli.")}


def upward_imports() -> dict[str, list[str]]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        bad = sorted(t for t in imports(path) if part(t) in FORBIDDEN.get(part(module), ()))
        if bad:
            found[module] = bad
    return found


def test_the_collector_sees_relative_and_absolute_imports():
    assert "overlap_cli.blend" in {t.rsplit(".", 1)[0] for t in imports(PACKAGE / "engine.py")}
    assert "overlap_cli.engine" in imports(PACKAGE / "commands" / "apply.py") | {
        t.rsplit(".", 1)[0] for t in imports(PACKAGE / "commands" / "apply.py")}
    assert "overlap_cli.model" in imports(PACKAGE / "blend" / "rig.py")


def test_nothing_imports_upwards():
    assert upward_imports() == {}
