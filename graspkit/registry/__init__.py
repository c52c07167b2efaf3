"""Plugin registry (pluggy): hook specifications, entry-point loading, component tables."""

from graspkit.registry.hookspecs import SLOT_HOOKS, hookimpl, hookspec
from graspkit.registry.manager import (
    AUTOLOAD_ENV,
    ENTRY_POINT_GROUP,
    Component,
    PluginInfo,
    Registry,
    get_registry,
    reset_registry,
)

__all__ = [
    "AUTOLOAD_ENV",
    "ENTRY_POINT_GROUP",
    "SLOT_HOOKS",
    "Component",
    "PluginInfo",
    "Registry",
    "get_registry",
    "hookimpl",
    "hookspec",
    "reset_registry",
]
