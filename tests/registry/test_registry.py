"""Plugin registry: built-ins through the same hooks, entry points, in-process plugins, errors."""

from __future__ import annotations

import importlib.metadata as md
import subprocess
import sys
import types

import pytest

import graspkit
from graspkit.core.errors import DuplicateComponentError, PluginLoadError, UnknownComponentError
from graspkit.registry import AUTOLOAD_ENV, Registry, get_registry, hookimpl
from graspkit.registry import manager as manager_mod

CODEC_DISTS = {
    "contact_graspnet": "graspkit-contact-graspnet",
    "l2g": "graspkit-l2g",
    "monograsp": "graspkit-monograsp",
}


def _plugin(**hooks):
    """A plugin object (module) whose hook functions return the given tables."""
    mod = types.ModuleType("test_plugin")
    for hook, table in hooks.items():

        def impl(table=table):
            return table

        impl.__name__ = hook
        setattr(mod, hook, hookimpl(impl))
    return mod


class Dummy:
    """A dummy component."""

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale


def test_builtins_registered_through_hooks():
    reg = Registry(autoload=False)
    assert "resnet18" in reg.names("backbone")
    comp = reg.get("backbone", "resnet18")
    assert comp.distribution == "graspkit"
    assert reg.names("representation") == []  # core knows no codec by name


def test_codec_plugins_come_from_their_own_distributions():
    reg = get_registry()
    for name, dist in CODEC_DISTS.items():
        comp = reg.get("representation", name)
        assert comp.distribution == dist, comp
    assert set(CODEC_DISTS) <= set(graspkit.list_representations())


def test_entry_points_are_loaded_lazily():
    code = (
        "import graspkit, graspkit.registry.manager as m; assert m._REGISTRY is None; "
        "graspkit.list_representations(); assert m._REGISTRY is not None; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"


def test_autoload_can_be_switched_off(monkeypatch):
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    reg = Registry()
    assert reg.names("representation") == []
    assert "resnet18" in reg.names("backbone")
    monkeypatch.setenv(AUTOLOAD_ENV, "0")
    assert "monograsp" in Registry().names("representation")


def test_in_process_plugin_register_and_unregister():
    reg = Registry(autoload=False)
    plugin = _plugin(graspkit_detectors={"dummy": Dummy})
    name = reg.register_plugin(plugin, "my-plugin")
    try:
        comp = reg.get("detector", "dummy")
        assert comp.plugin == "my-plugin" and comp.distribution == "<in-process>"
        assert reg.create("detector", "dummy", scale=2.0).scale == 2.0
        infos = {p.name: p for p in reg.plugins()}
        assert [c.name for c in infos["my-plugin"].components] == ["dummy"]
    finally:
        reg.unregister_plugin(name)
    assert "dummy" not in reg.names("detector")


def test_duplicate_name_names_both_distributions():
    reg = get_registry()
    plugin = _plugin(graspkit_representations={"monograsp": Dummy})
    with pytest.raises(DuplicateComponentError) as exc:
        reg.register_plugin(plugin, "impostor", distribution="impostor-dist")
    msg = str(exc.value)
    assert "graspkit-monograsp" in msg and "impostor-dist" in msg and "'monograsp'" in msg
    # the failed registration left nothing behind
    assert reg.get("representation", "monograsp").distribution == "graspkit-monograsp"
    assert not reg.pm.has_plugin("impostor")


def test_unknown_component_lists_valid_names():
    with pytest.raises(UnknownComponentError) as exc:
        graspkit.get_representation("monograps")
    assert "monograps" in str(exc.value) and "monograsp" in str(exc.value) and "l2g" in str(exc.value)
    with pytest.raises(UnknownComponentError, match="valid slots"):
        get_registry().names("nonexistent_slot")


def test_plugin_failing_to_import_is_reported_by_name(monkeypatch):
    broken = md.EntryPoint(name="broken_plugin", value="graspkit_no_such_module_xyz", group="graspkit")
    real = md.entry_points

    def fake_entry_points(**kw):
        eps = list(real(**kw))
        return [*eps, broken] if kw.get("group") == "graspkit" else eps

    monkeypatch.setattr(manager_mod.md, "entry_points", fake_entry_points)
    with pytest.raises(PluginLoadError) as exc:
        Registry()
    assert "broken_plugin" in str(exc.value) and "graspkit_no_such_module_xyz" in str(exc.value)
    assert AUTOLOAD_ENV in str(exc.value)


def test_hook_that_raises_is_reported_by_plugin_name():
    mod = types.ModuleType("raising")

    @hookimpl
    def graspkit_heads():
        raise RuntimeError("boom")

    mod.graspkit_heads = graspkit_heads
    reg = Registry(autoload=False)
    with pytest.raises(PluginLoadError, match=r"'raiser'.*boom"):
        reg.register_plugin(mod, "raiser")
    assert not reg.pm.has_plugin("raiser")


def test_non_callable_factory_is_rejected():
    reg = Registry(autoload=False)
    with pytest.raises(PluginLoadError, match="not callable"):
        reg.register_plugin(_plugin(graspkit_heads={"x": 3}), "bad")


def test_same_plugin_name_twice_is_an_error():
    reg = Registry(autoload=False)
    reg.register_plugin(_plugin(graspkit_heads={"a": Dummy}), "twice")
    with pytest.raises(DuplicateComponentError, match="twice"):
        reg.register_plugin(_plugin(graspkit_heads={"b": Dummy}), "twice", distribution="other")


def test_plugins_cli_lists_distribution_and_components():
    from graspkit.cli import format_plugins

    table = format_plugins()
    for name, dist in CODEC_DISTS.items():
        assert any(dist in line and name in line for line in table.splitlines()), (name, table)
    assert "graspkit.builtin.backbones" in table and "resnet18" in table
