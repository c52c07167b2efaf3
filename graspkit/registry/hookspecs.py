"""Hook specifications of graspkit's plugin system (pluggy, project name ``"graspkit"``).

A plugin is any module or object with functions marked ``@graspkit.hookimpl`` whose names
are the hooks below. Each *slot* hook returns a mapping ``name -> factory``; a factory is
a callable (usually a class) that builds the component from keyword arguments taken
from the component's config group.

Third-party packages register a plugin module through the ``graspkit`` entry-point group::

    [project.entry-points.graspkit]
    my_plugin = "my_package.graspkit_plugin"

graspkit's own built-in components are registered through the very same hooks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import pluggy

PROJECT = "graspkit"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

Factory = Callable[..., Any]

SLOT_HOOKS: dict[str, str] = {
    "representation": "graspkit_representations",
    "detector": "graspkit_detectors",
    "normal_source": "graspkit_normal_sources",
    "backbone": "graspkit_backbones",
    "head": "graspkit_heads",
    "method": "graspkit_methods",
}
"""Plugin slot -> hook name. Each slot is also a Hydra config group."""


@hookspec
def graspkit_representations() -> Mapping[str, Factory]:
    """Grasp representation codecs: ``name -> factory() -> Representation``."""


@hookspec
def graspkit_detectors() -> Mapping[str, Factory]:
    """Keypoint detectors (image -> 2D keypoints with scores)."""


@hookspec
def graspkit_normal_sources() -> Mapping[str, Factory]:
    """Dense geometry heads producing camera-frame per-pixel normals."""


@hookspec
def graspkit_backbones() -> Mapping[str, Factory]:
    """Feature extractors that detectors and geometry heads are built on."""


@hookspec
def graspkit_heads() -> Mapping[str, Factory]:
    """Per-keypoint geometry heads regressing a representation's fields."""


@hookspec
def graspkit_methods() -> Mapping[str, Factory]:
    """Complete grasp methods for evaluation protocols: a factory builds an object with
    ``predict_grasps(batch) -> list[GraspSet]`` (base frame, scored), e.g. a trained MonoGraspNet
    pipeline or a depth-based baseline."""
