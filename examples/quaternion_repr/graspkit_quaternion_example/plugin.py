"""Entry-point module: what graspkit loads from the ``graspkit`` entry-point group."""

from __future__ import annotations

from graspkit import hookimpl
from graspkit_quaternion_example.codec import QuaternionRepresentation


@hookimpl
def graspkit_representations() -> dict[str, type[QuaternionRepresentation]]:
    return {"quaternion": QuaternionRepresentation}
