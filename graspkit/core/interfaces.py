"""The component contracts of a grasp pipeline: `Detector`, `NormalSource`, `GeometryHead`.

Beside :class:`~graspkit.core.representation.Representation` (the codec between a canonical
``GraspSet`` and named fields), the design names the components a pipeline composes. Each is a
``typing.Protocol``: a plugin satisfies it by shape, not by inheritance, and the registry test
checks every registered component against its slot's protocol (:data:`SLOT_PROTOCOLS`).

Fields are covered by *role*, never by name. A representation's :class:`FieldSpec` may carry a
``role`` from :data:`FIELD_ROLES`; a component declares the roles it ``provides``; the pipeline
maps provided roles to the representation's fields, and the head regresses every field no
component covers. A third-party representation calling its keypoint ``"uv"`` instead of ``"p"``
therefore composes exactly like MonoGraspNet's.

Conventions (shared by every component):
    * images ``(B, 3, H, W)`` float RGB in ``[0, 1]``; pixels ``(u, v)`` = (column, row), the
      centre of the top-left pixel is ``(0, 0)``;
    * normals are camera-frame (OpenCV: x right, y down, z forward), unit length, pointing out
      of the surface (towards the camera for visible surfaces);
    * depths are camera-frame z in metres; widths metres; angles radians.

The protocols are written against duck-typed arrays (``torch.Tensor`` in graspkit's own
components); this module imports neither torch nor any component.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

from graspkit.core.representation import Representation
from graspkit.core.roles import FIELD_ROLES


class DetectionsLike(Protocol):
    """One image's detections: ``keypoints (K, 2)`` px ``(u, v)`` and ``scores (K,)`` in
    ``[0, 1]``, best first."""

    keypoints: Any
    scores: Any


@runtime_checkable
class Detector(Protocol):
    """Image -> 2D keypoints with scores.

    Attributes:
        consumes: batch keys read (``("image",)``; ``("keypoints",)`` for the ground-truth
            detector); when it names more than ``"image"`` the pipeline passes ``batch=`` to
            :meth:`detect`.
        produces: what each detection carries (``("keypoints", "scores")``).
        provides: field roles the detections cover (``("keypoint",)``).
    """

    consumes: tuple[str, ...]
    produces: tuple[str, ...]
    provides: tuple[str, ...]

    def detect(self, image: Any, *, top_k: int, threshold: float, **kwargs: Any) -> Sequence[DetectionsLike]:
        """``image (B, 3, H, W)`` in ``[0, 1]`` -> ``B`` detections, at most ``top_k`` each, scores
        at least ``threshold``."""
        ...


@runtime_checkable
class NormalSource(Protocol):
    """A dense geometry head: batch -> per-pixel camera-frame outward normals.

    Attributes:
        consumes: batch keys read (``("image",)`` for a network, ``("depth", "K")`` from depth,
            ``("normals",)`` for ground truth).
        produces: output keys: ``("normals",)`` (optionally also ``"kappa"``, ``"valid"``), or
            ``()`` for a source that gives no normals (the "w/o normal" ablation).
        provides: field roles its output covers (``("closing_direction",)`` when it produces
            normals, else ``()``; a source built with ``closing_direction=False`` provides ``()``
            too: its normals are only head inputs and the head regresses the closing direction).
        out_channels: channels it adds to a keypoint crop (3 for normals, 0 for none).
    """

    consumes: tuple[str, ...]
    produces: tuple[str, ...]
    provides: tuple[str, ...]
    out_channels: int

    def __call__(self, batch: Mapping[str, Any]) -> Mapping[str, Any]:
        """``batch`` -> ``{"normals": (B, 3, H, W) unit, camera frame, outward, ...}``."""
        ...


@runtime_checkable
class GeometryHead(Protocol):
    """A per-keypoint geometry head: crops -> the representation fields no other component covers.

    Attributes:
        field_names: the fields it regresses, in the representation's units and frames.
        in_chans: channels of the crops it takes (3 RGB + the normal source's ``out_channels``).
    """

    field_names: tuple[str, ...]
    in_chans: int

    def __call__(self, crops: Any) -> Mapping[str, Any]:
        """``crops (K, in_chans, S, S)`` -> ``{name: (K, *spec.shape)}``."""
        ...


SLOT_PROTOCOLS: dict[str, type] = {
    "representation": Representation,
    "detector": Detector,
    "normal_source": NormalSource,
    "head": GeometryHead,
}
"""Plugin slot -> the protocol its components satisfy (backbones are plain feature extractors,
methods are evaluation adapters: neither is part of the pipeline contract)."""


def provided_roles(component: Any) -> tuple[str, ...]:
    """The field roles ``component`` declares it provides (``()`` when it declares none)."""
    return tuple(getattr(component, "provides", ()) or ())


def fields_for_roles(rep: Representation, roles: Sequence[str]) -> dict[str, str]:
    """``role -> field name`` of the fields of ``rep`` that carry one of ``roles``."""
    wanted = set(roles)
    return {f.role: f.name for f in rep.fields if getattr(f, "role", None) in wanted}


__all__ = [
    "FIELD_ROLES",
    "SLOT_PROTOCOLS",
    "DetectionsLike",
    "Detector",
    "GeometryHead",
    "NormalSource",
    "fields_for_roles",
    "provided_roles",
]
