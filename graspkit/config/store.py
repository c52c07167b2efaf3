"""Fill Hydra's ConfigStore with one option per registered component and slot."""

from __future__ import annotations

import inspect
import json
from typing import Any

from graspkit.registry import Registry, get_registry

CONFIG_MODULE = "graspkit.conf"
CONFIG_PATH = "pkg://graspkit.conf"


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def factory_options(factory: Any) -> dict[str, Any]:
    """Keyword options of a component factory with their defaults (JSON-able ones only;
    parameters without a default are listed with ``None`` only if annotated Optional)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return {}
    opts: dict[str, Any] = {}
    for p in sig.parameters.values():
        if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL) or p.name == "self":
            continue
        if p.default is not inspect.Parameter.empty and _jsonable(p.default):
            opts[p.name] = p.default
    return opts


def accepted_options(factory: Any) -> tuple[set[str], bool]:
    """(named keyword parameters, whether ``**kwargs`` is accepted) of a factory."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return set(), True
    names = {p.name for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    var_kw = any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())
    return names, var_kw


def component_node(slot: str, name: str, registry: Registry | None = None) -> dict[str, Any]:
    """The config node for component ``name`` of ``slot``: ``{name, options}``."""
    reg = registry or get_registry()
    comp = reg.get(slot, name)
    return {"name": name, "options": factory_options(comp.factory)}


def register_component_configs(registry: Registry | None = None) -> None:
    """Store ``<slot>/<name>`` options in Hydra's ConfigStore for every registered component
    (idempotent; call before composing)."""
    from hydra.core.config_store import ConfigStore

    reg = registry or get_registry()
    cs = ConfigStore.instance()
    for slot in reg.slots:
        for name in reg.names(slot):
            cs.store(group=slot, name=name, node=component_node(slot, name, reg), provider="graspkit-registry")


def compose_config(config_name: str, overrides: list[str] | None = None) -> Any:
    """Compose packaged app config ``config_name`` with Hydra's compose API (no job is run,
    no working-directory change): for tests, notebooks and scripts.

    Raises:
        ConfigError: an override of a renamed key (:func:`graspkit.config.hydra.check_renamed_keys`).
    """
    from hydra import compose, initialize_config_module

    from graspkit.config.hydra import check_renamed_keys

    check_renamed_keys(list(overrides or []))
    register_component_configs()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        return compose(config_name, overrides=list(overrides or []))
