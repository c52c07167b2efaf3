"""The package's layering (README "Layers"): imports point downward only, no cycles, no CLI imports.

Read statically from every module's ``import`` statements (module level and inside functions
alike, since a lazy import is still a dependency). ``__main__`` modules are entry points and may
import an app.
"""

from __future__ import annotations

import ast
from pathlib import Path

import graspkit

ROOT = Path(graspkit.__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("core", "conf"),
    ("io", "registry", "bundled", "progress"),
    ("graspkit", "config", "sim", "render"),
    ("data",),
    ("components", "testing"),
    ("pipeline",),
    ("baselines", "infer", "bop"),
    ("eval",),
    ("train",),
    ("apps", "builtin"),
    ("cli",),
)
"""Bottom to top. ``graspkit`` is the package root (its ``__init__``: the public API over the core
and the registry); ``conf`` holds the packaged YAML configs; ``builtin`` holds graspkit's own
plugins, which the registry loads by name."""

LEVEL = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def _unit(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "graspkit":
        return None
    return parts[1] if len(parts) > 1 else "graspkit"


def _edges() -> list[tuple[str, str, str]]:
    """``(importer unit, imported unit, "file:line")`` for every graspkit-internal import."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "__main__.py":
            continue
        rel = path.relative_to(ROOT)
        src = "graspkit" if rel.name == "__init__.py" and len(rel.parts) == 1 else rel.parts[0].removesuffix(".py")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                dst = _unit(name)
                if dst is not None and dst != src:
                    out.append((src, dst, f"{rel}:{node.lineno}"))
    return out


def test_every_unit_has_a_layer():
    units = {p.name.removesuffix(".py") for p in ROOT.iterdir() if (p.is_dir() and (p / "__init__.py").exists())}
    units |= {p.stem for p in ROOT.glob("*.py") if p.stem not in ("__init__", "__main__")}
    assert units - set(LEVEL) == set(), "add the new subpackage/module to LAYERS (and the README's layering)"


def test_imports_point_downward():
    upward = [f"{where}: {src} imports {dst}" for src, dst, where in _edges() if LEVEL[dst] >= LEVEL[src]]
    assert not upward, "imports that do not point down the layering:\n" + "\n".join(upward)


def test_nothing_imports_the_cli():
    assert not [where for _, dst, where in _edges() if dst == "cli"]


def test_the_check_sees_lazy_imports():
    """A function-level import counts (else the layering test could pass on hidden cycles)."""
    assert ("eval", "pipeline") in {(s, d) for s, d, _ in _edges()}
    assert ("registry", "core") in {(s, d) for s, d, _ in _edges()}
