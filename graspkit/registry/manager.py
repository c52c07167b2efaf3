"""The component registry: pluggy plugins -> per-slot ``name -> Component`` tables.

* Built-in plugin modules (``graspkit.builtin.*``) are always registered.
* Entry points of the ``graspkit`` group are loaded lazily, on first use of the
  registry, unless ``GRASPKIT_DISABLE_PLUGIN_AUTOLOAD`` is set to a non-empty value
  other than ``0``.
* A plugin that fails to import or whose hook raises is reported by name
  (:class:`PluginLoadError`), never dropped.
* One name registered twice in the same slot is an error naming both distributions
  (:class:`DuplicateComponentError`).
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import pluggy

from graspkit.core.errors import DuplicateComponentError, PluginLoadError, UnknownComponentError
from graspkit.registry import hookspecs

ENTRY_POINT_GROUP = "graspkit"
AUTOLOAD_ENV = "GRASPKIT_DISABLE_PLUGIN_AUTOLOAD"
BUILTIN_MODULES = (
    "graspkit.builtin.backbones",
    "graspkit.builtin.detectors",
    "graspkit.builtin.normals",
    "graspkit.builtin.heads",
    "graspkit.builtin.methods",
)
BUILTIN_DISTRIBUTION = "graspkit"


@dataclass(frozen=True)
class Component:
    """A registered component: which slot, which name, how to build it, who registered it."""

    slot: str
    name: str
    factory: Callable[..., Any]
    plugin: str
    distribution: str

    @property
    def description(self) -> str:
        doc = getattr(self.factory, "__doc__", None) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""


@dataclass
class PluginInfo:
    name: str
    distribution: str
    version: str
    components: list[Component] = field(default_factory=list)


class Registry:
    """Plugin manager plus the component tables built from its hooks."""

    def __init__(self, *, autoload: bool | None = None) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._dist: dict[str, tuple[str, str]] = {}  # plugin name -> (distribution, version)
        self._tables: dict[str, dict[str, Component]] | None = None
        self._lock = threading.RLock()
        for modname in BUILTIN_MODULES:
            self._register(importlib.import_module(modname), modname, BUILTIN_DISTRIBUTION, _version("graspkit"))
        if autoload is None:
            autoload = os.environ.get(AUTOLOAD_ENV, "") in ("", "0")
        if autoload:
            self.load_entry_points()

    # ------------------------------------------------------------------ plugins
    def _register(self, plugin: object, name: str, dist: str, version: str) -> None:
        with self._lock:
            if self.pm.has_plugin(name):
                other = self._dist.get(name, ("?", ""))[0]
                raise DuplicateComponentError(
                    f"plugin name {name!r} registered twice: by distribution {other!r} and by {dist!r}"
                )
            self.pm.register(plugin, name=name)
            self._dist[name] = (dist, version)
            self._tables = None
            try:
                self._build_tables()
            except Exception:
                self.pm.unregister(name=name)
                del self._dist[name]
                self._tables = None
                raise

    def load_entry_points(self) -> None:
        """Import every ``graspkit`` entry point and register it (errors name the plugin)."""
        for ep in sorted(md.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist is not None else "?"
            version = ep.dist.version if ep.dist is not None else ""
            if self.pm.has_plugin(ep.name) and self._dist.get(ep.name, ("",))[0] == dist:
                continue
            try:
                plugin = ep.load()
            except Exception as exc:
                raise PluginLoadError(
                    f"plugin {ep.name!r} (distribution {dist!r}, entry point {ep.value!r}) failed to import: "
                    f"{type(exc).__name__}: {exc}. Set {AUTOLOAD_ENV}=1 to start without plugins."
                ) from exc
            self._register(plugin, ep.name, dist, version)

    def register_plugin(self, plugin: object, name: str | None = None, *, distribution: str = "<in-process>") -> str:
        """Register an in-process plugin (module or object with ``@hookimpl`` functions);
        returns its name. No installation needed (used by tests and notebooks)."""
        name = name or getattr(plugin, "__name__", None) or f"plugin-{id(plugin)}"
        self._register(plugin, name, distribution, "")
        return name

    def unregister_plugin(self, name: str) -> None:
        with self._lock:
            self.pm.unregister(name=name)
            self._dist.pop(name, None)
            self._tables = None

    @contextmanager
    def plugin(self, plugin: object, name: str | None = None) -> Iterator[str]:
        """Context manager: register ``plugin`` in-process, unregister it on exit."""
        pname = self.register_plugin(plugin, name)
        try:
            yield pname
        finally:
            self.unregister_plugin(pname)

    # ------------------------------------------------------------------ tables
    def _build_tables(self) -> dict[str, dict[str, Component]]:
        with self._lock:
            if self._tables is not None:
                return self._tables
            tables: dict[str, dict[str, Component]] = {slot: {} for slot in hookspecs.SLOT_HOOKS}
            for slot, hook_name in hookspecs.SLOT_HOOKS.items():
                caller = getattr(self.pm.hook, hook_name)
                for impl in caller.get_hookimpls():
                    pname = impl.plugin_name
                    dist = self._dist.get(pname, ("?", ""))[0]
                    try:
                        result = impl.function()
                    except Exception as exc:
                        raise PluginLoadError(
                            f"plugin {pname!r} (distribution {dist!r}) raised in {hook_name}: "
                            f"{type(exc).__name__}: {exc}"
                        ) from exc
                    if result is None:
                        continue
                    for cname, factory in dict(result).items():
                        if not callable(factory):
                            raise PluginLoadError(
                                f"plugin {pname!r} (distribution {dist!r}): {slot} {cname!r} is not callable"
                            )
                        if cname in tables[slot]:
                            prev = tables[slot][cname]
                            raise DuplicateComponentError(
                                f"{slot} {cname!r} registered twice: by plugin {prev.plugin!r} "
                                f"(distribution {prev.distribution!r}) and by plugin {pname!r} (distribution {dist!r})"
                            )
                        tables[slot][cname] = Component(slot, cname, factory, pname, dist)
            self._tables = tables
            return tables

    @property
    def slots(self) -> tuple[str, ...]:
        return tuple(hookspecs.SLOT_HOOKS)

    def components(self, slot: str) -> dict[str, Component]:
        tables = self._build_tables()
        if slot not in tables:
            raise UnknownComponentError(f"unknown plugin slot {slot!r}; valid slots: {sorted(tables)}")
        return dict(tables[slot])

    def names(self, slot: str) -> list[str]:
        return sorted(self.components(slot))

    def get(self, slot: str, name: str) -> Component:
        table = self.components(slot)
        if name not in table:
            raise UnknownComponentError(f"unknown {slot} {name!r}; registered {slot}s: {sorted(table) or 'none'}")
        return table[name]

    def create(self, slot: str, name: str, **kwargs: Any) -> Any:
        """Build component ``name`` of ``slot`` with ``kwargs``.

        Raises:
            UnknownComponentError: no such component.
            ConfigError: an option the factory does not take (a typo), or a required one missing;
                the message lists the factory's options.
        """
        factory = self.get(slot, name).factory
        check_factory_options(factory, kwargs, f"{slot} {name!r}")
        return factory(**kwargs)

    def plugins(self) -> list[PluginInfo]:
        tables = self._build_tables()
        infos: dict[str, PluginInfo] = {}
        for pname, (dist, version) in self._dist.items():
            infos[pname] = PluginInfo(pname, dist, version)
        for table in tables.values():
            for comp in table.values():
                infos[comp.plugin].components.append(comp)
        return sorted(infos.values(), key=lambda p: (p.distribution != BUILTIN_DISTRIBUTION, p.name))


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return ""


_REGISTRY: Registry | None = None
_REGISTRY_LOCK = threading.Lock()


def get_registry() -> Registry:
    """The process-wide registry, built (and entry points loaded) on first call."""
    global _REGISTRY
    with _REGISTRY_LOCK:
        if _REGISTRY is None:
            _REGISTRY = Registry()
        return _REGISTRY


def reset_registry() -> None:
    """Forget the process-wide registry (next use rebuilds it; for tests)."""
    global _REGISTRY
    with _REGISTRY_LOCK:
        _REGISTRY = None


def check_factory_options(factory: Callable[..., Any], options: dict[str, Any], who: str) -> None:
    """Refuse options ``factory`` cannot take, before calling it (a typo'd option would otherwise be
    a bare ``TypeError`` from deep inside).

    Raises:
        ConfigError: naming the unknown or missing options and listing the accepted ones.
    """
    import inspect

    from graspkit.core.errors import ConfigError

    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # builtins without a signature: let the call decide
        return
    try:
        sig.bind(**options)
    except TypeError as exc:
        accepted = [p.name for p in sig.parameters.values() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        unknown = [] if takes_any else sorted(set(options) - set(accepted))
        detail = f"unknown option(s) {unknown}" if unknown else str(exc)
        raise ConfigError(f"{who}: {detail}; it takes {accepted}") from None
