"""The plugin registers ``contact_graspnet`` through graspkit's entry points and hooks."""

from __future__ import annotations

import importlib.metadata as md

import graspkit
from graspkit import Representation
from graspkit.registry import ENTRY_POINT_GROUP, Registry
from graspkit_contact_graspnet import ContactGraspNetRepresentation
from graspkit_contact_graspnet import plugin as plugin_module


def test_entry_point_is_installed():
    eps = [ep for ep in md.entry_points(group=ENTRY_POINT_GROUP) if ep.name == "contact_graspnet"]
    assert len(eps) == 1
    assert eps[0].value == "graspkit_contact_graspnet.plugin"
    assert eps[0].dist is not None and eps[0].dist.name == "graspkit-contact-graspnet"


def test_global_registry():
    assert "contact_graspnet" in graspkit.list_representations()
    rep = graspkit.get_representation("contact_graspnet")
    assert isinstance(rep, ContactGraspNetRepresentation)
    assert isinstance(rep, Representation)
    comp = graspkit.get_registry().get("representation", "contact_graspnet")
    assert comp.distribution == "graspkit-contact-graspnet"
    # options reach the factory
    assert graspkit.get_representation("contact_graspnet", min_sin_angle=0.01).min_sin_angle == 0.01


def test_in_process_registration_without_entry_points():
    reg = Registry(autoload=False)
    assert "contact_graspnet" not in reg.names("representation")
    with reg.plugin(plugin_module, "cgn-test"):
        assert isinstance(reg.create("representation", "contact_graspnet"), ContactGraspNetRepresentation)
    assert "contact_graspnet" not in reg.names("representation")
