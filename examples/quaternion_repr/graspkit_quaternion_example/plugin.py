"""Entry-point module: what graspkit loads from the ``graspkit`` entry-point group."""

from __future__ import annotations

from graspkit import hookimpl
from graspkit.core import BaseRepresentation
from graspkit_quaternion_example.codec import QuaternionRepresentation
from graspkit_quaternion_example.renamed import KeypointDepthRepresentation


@hookimpl
def graspkit_representations() -> dict[str, type[BaseRepresentation]]:
    return {"quaternion": QuaternionRepresentation, "keypoint_depth": KeypointDepthRepresentation}
