"""The package's layering (README "Layers"): imports point downward only, no cycles, no CLI imports;
inside a subpackage split by concern (``data.format``, ``eval.protocols``) the same holds for its
modules.

Read statically from every module's ``import`` statements (module level and inside functions
alike, since a lazy import is still a dependency). ``__main__`` modules are entry points and may
import an app.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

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

PACKAGE_LAYERS: dict[str, tuple[tuple[str, ...], ...]] = {
    "data.format": (
        ("spec", "errors"),
        ("encoding", "arrays"),
        ("manifest",),
        ("data",),
        ("validation", "paths"),
        ("writer", "reader"),
    ),
    "eval.protocols": (
        ("config",),
        ("scenes",),
        ("trials",),
        ("single", "clutter", "summary"),
        ("app",),
    ),
}
"""Bottom to top, the modules of a subpackage split by concern (as pluggy's ``_hooks``,
``_manager``, ``_callers``); its ``__init__`` re-exports them and sits on top, so no module of the
package imports the package itself."""


def _unit(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "graspkit":
        return None
    return parts[1] if len(parts) > 1 else "graspkit"


def _imports(path: Path) -> Iterator[tuple[str, int]]:
    """``(imported module, line)`` of every absolute import statement of ``path``."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, node.lineno


def _edges() -> list[tuple[str, str, str]]:
    """``(importer unit, imported unit, "file:line")`` for every graspkit-internal import."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "__main__.py":
            continue
        rel = path.relative_to(ROOT)
        src = "graspkit" if rel.name == "__init__.py" and len(rel.parts) == 1 else rel.parts[0].removesuffix(".py")
        for name, line in _imports(path):
            dst = _unit(name)
            if dst is not None and dst != src:
                out.append((src, dst, f"{rel}:{line}"))
    return out


def _package_modules(package: str) -> list[Path]:
    return sorted(p for p in ROOT.joinpath(*package.split(".")).glob("*.py") if p.stem not in ("__init__", "__main__"))


def _package_edges(package: str) -> list[tuple[str, str, str]]:
    """``(importer module, imported module, "file:line")`` between the modules of ``package``
    (the package itself counts as ``__init__``)."""
    dotted = f"graspkit.{package}"
    out = []
    for path in _package_modules(package):
        for name, line in _imports(path):
            if name == dotted or name.startswith(dotted + "."):
                dst = name.removeprefix(dotted).lstrip(".").split(".")[0] or "__init__"
                if dst != path.stem:
                    out.append((path.stem, dst, f"{path.relative_to(ROOT)}:{line}"))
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


@pytest.mark.parametrize("package", sorted(PACKAGE_LAYERS))
def test_every_module_of_a_split_package_has_a_layer(package):
    levels = {m for layer in PACKAGE_LAYERS[package] for m in layer}
    assert {p.stem for p in _package_modules(package)} == levels, f"update PACKAGE_LAYERS[{package!r}]"


@pytest.mark.parametrize("package", sorted(PACKAGE_LAYERS))
def test_modules_of_a_split_package_import_downward(package):
    level = {m: i for i, layer in enumerate(PACKAGE_LAYERS[package]) for m in layer}
    level["__init__"] = len(PACKAGE_LAYERS[package])
    edges = _package_edges(package)
    assert edges, "the check sees no import between the package's modules"
    upward = [f"{where}: {src} imports {dst}" for src, dst, where in edges if level[dst] >= level[src]]
    assert not upward, f"imports inside {package} that do not point down its layering:\n" + "\n".join(upward)
