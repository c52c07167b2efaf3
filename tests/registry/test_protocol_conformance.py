"""Every registered pipeline component satisfies its slot's protocol (graspkit.core.interfaces)."""

from __future__ import annotations

import pytest

from graspkit.core.interfaces import SLOT_PROTOCOLS, Detector, GeometryHead, NormalSource
from graspkit.core.representation import FieldSpec, Representation
from graspkit.core.roles import FIELD_ROLES
from graspkit.registry import get_registry


def _build(slot: str, name: str):
    reg = get_registry()
    if slot != "head":
        return reg.create(slot, name)
    mono = reg.create("representation", "monograsp")
    fields = [f for f in mono.fields if f.role not in ("keypoint", "closing_direction")]
    return reg.create(slot, name, fields=fields, max_width=0.08, backbone="resnet18", in_chans=6)


@pytest.mark.parametrize(
    ("slot", "name"),
    [(slot, name) for slot in SLOT_PROTOCOLS for name in get_registry().names(slot)],
)
def test_registered_component_satisfies_its_protocol(slot, name):
    component = _build(slot, name)
    protocol = SLOT_PROTOCOLS[slot]
    assert isinstance(component, protocol), f"{slot} {name!r} does not satisfy {protocol.__name__}"
    if slot == "representation":
        for spec in component.fields:
            assert spec.role is None or spec.role in FIELD_ROLES
    if slot in ("detector", "normal_source"):
        assert set(component.provides) <= set(FIELD_ROLES)


def test_protocols_reject_what_does_not_conform():
    class NotADetector:
        consumes = ("image",)

    assert not isinstance(NotADetector(), Detector)
    assert not isinstance(object(), NormalSource)
    assert not isinstance(object(), GeometryHead)
    assert not isinstance(object(), Representation)


def test_field_roles_are_validated():
    from graspkit.core.errors import FieldError

    with pytest.raises(FieldError, match=r"unknown role 'depthh'"):
        FieldSpec("d", (), "m", "camera", role="depthh")


def test_roles_of_the_builtin_codecs():
    """Pinned: which field of each codec a detector / normal source covers."""
    from graspkit.core.interfaces import fields_for_roles

    reg = get_registry()
    mono = reg.create("representation", "monograsp")
    assert fields_for_roles(mono, ["keypoint", "closing_direction", "depth", "width", "angle"]) == {
        "keypoint": "p", "closing_direction": "n_x", "depth": "d", "width": "w", "angle": "phi",
    }  # fmt: skip
    cgn = reg.create("representation", "contact_graspnet")
    assert fields_for_roles(cgn, ["keypoint", "closing_direction"]) == {"closing_direction": "n_x"}
