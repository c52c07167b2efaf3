"""graspkit: 6-DoF parallel-jaw grasping from images, built around grasp representations.

Public API (math core re-exported, plus the representation registry)::

    import graspkit
    graspkit.list_representations()          # ['contact_graspnet', 'l2g', 'monograsp', ...]
    rep = graspkit.get_representation("monograsp")
    fields = rep.encode(grasps, graspkit.CodecContext(...))
"""

from __future__ import annotations

import importlib.metadata as _metadata
from typing import Any

from graspkit.core import (
    BaseRepresentation,
    CameraIntrinsics,
    CodecContext,
    Fields,
    FieldSpec,
    GraspSet,
    ParallelJawGripper,
    Representation,
    grasp_pose_errors,
    se3,
)
from graspkit.core import convert as _convert_with
from graspkit.core.errors import *  # noqa: F403
from graspkit.registry import get_registry, hookimpl

try:
    __version__ = _metadata.version("graspkit")
except _metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
    __version__ = "0+unknown"


def list_representations() -> list[str]:
    """Names of every registered representation, sorted."""
    return get_registry().names("representation")


def get_representation(name: str, **options: Any) -> Representation:
    """Build the representation registered as ``name`` (options go to its factory).

    Raises:
        UnknownComponentError: listing the registered names.
    """
    return get_registry().create("representation", name, **options)


def convert(
    fields: Fields, source: str | Representation, target: str | Representation, context: CodecContext
) -> Fields:
    """Re-express ``fields`` of representation ``source`` in ``target`` via the canonical GraspSet."""
    src = get_representation(source) if isinstance(source, str) else source
    dst = get_representation(target) if isinstance(target, str) else target
    return _convert_with(fields, src, dst, context)


__all__ = [
    "BaseRepresentation",
    "CameraIntrinsics",
    "CodecContext",
    "FieldSpec",
    "Fields",
    "GraspSet",
    "ParallelJawGripper",
    "Representation",
    "convert",
    "get_registry",
    "get_representation",
    "grasp_pose_errors",
    "hookimpl",
    "list_representations",
    "se3",
]
