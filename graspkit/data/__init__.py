"""graspkit's data layer: synthetic scenes, rendering, labels and dataset IO.

This package currently exports the parametric household-object library
(:mod:`graspkit.data.objects`).
"""

from graspkit.data.objects import (
    FAMILIES,
    MATERIAL_CLASSES,
    SECTIONS,
    SPLITS,
    FamilySpec,
    MaterialClass,
    MeshFileNotFoundError,
    MeshLoadError,
    ObjectBuildError,
    ObjectModel,
    ObjectSpecError,
    Split,
    UnknownObjectError,
    families_in_split,
    load_object,
    make_object,
    object_library,
)

__all__ = [
    "FAMILIES",
    "MATERIAL_CLASSES",
    "SECTIONS",
    "SPLITS",
    "FamilySpec",
    "MaterialClass",
    "MeshFileNotFoundError",
    "MeshLoadError",
    "ObjectBuildError",
    "ObjectModel",
    "ObjectSpecError",
    "Split",
    "UnknownObjectError",
    "families_in_split",
    "load_object",
    "make_object",
    "object_library",
]
