"""graspkit plugin module (entry point ``contact_graspnet`` in the ``graspkit`` group)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from graspkit import hookimpl
from graspkit_contact_graspnet.codec import ContactGraspNetRepresentation


@hookimpl
def graspkit_representations() -> Mapping[str, Callable[..., Any]]:
    """Registers the ``contact_graspnet`` representation."""
    return {"contact_graspnet": ContactGraspNetRepresentation}
