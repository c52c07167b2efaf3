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
    """Grasp representation codecs: ``name -> factory(**options)`` returning a
    :class:`graspkit.core.Representation` (fields with roles, ``encode``/``decode``,
    ``representable_mask``/``degenerate_mask``; subclass :class:`graspkit.core.BaseRepresentation`)."""


@hookspec
def graspkit_detectors() -> Mapping[str, Factory]:
    """Keypoint detectors: ``name -> factory(**options)`` returning a
    :class:`graspkit.core.interfaces.Detector` (image -> 2D keypoints with scores; declares the
    field roles it ``provides``, usually ``("keypoint",)``)."""


@hookspec
def graspkit_normal_sources() -> Mapping[str, Factory]:
    """Dense geometry heads: ``name -> factory(**options)`` returning a
    :class:`graspkit.core.interfaces.NormalSource` (batch -> camera-frame outward per-pixel
    normals; ``provides`` ``("closing_direction",)`` when it produces normals and is built with
    ``closing_direction=True``, the default; ``()`` when its normals are only head inputs)."""


@hookspec
def graspkit_backbones() -> Mapping[str, Factory]:
    """Feature extractors: ``name -> factory(in_chans=..., **timm-style options)`` returning a
    ``torch.nn.Module`` (pooled features, or with ``features_only=True`` a multi-scale extractor
    with ``feature_info``). Every component resolves backbone names through this slot
    (:func:`graspkit.components.backbones.build_backbone`)."""


@hookspec
def graspkit_heads() -> Mapping[str, Factory]:
    """Per-keypoint geometry heads: ``name -> factory(fields=..., max_width=..., backbone=...,
    in_chans=..., backbone_kwargs=..., **options)`` returning a
    :class:`graspkit.core.interfaces.GeometryHead` that regresses the given fields (the
    representation's fields no other component covers) from keypoint crops."""


@hookspec
def graspkit_methods() -> Mapping[str, Factory]:
    """Complete grasp methods for evaluation protocols: a factory builds an object with
    ``predict_grasps(batch) -> list[GraspSet]`` (base frame, scored), e.g. a trained MonoGraspNet
    pipeline or a depth-based baseline."""
