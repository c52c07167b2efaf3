"""{uv, closing, z, opening, tilt}: MonoGraspNet's parameters under a third party's own names.

A representation whose fields mean what MonoGraspNet's {p, n_x, d, w, phi} mean but are called
otherwise. It declares each field's *role* (:mod:`graspkit.core.roles`), so graspkit's pipeline,
trainer and inference cover it exactly like the built-in codec: the detector fills ``uv`` (role
``keypoint``), the normal source ``closing`` (role ``closing_direction``), the head regresses
``z``, ``opening`` and ``tilt``. The math is the registered ``monograsp`` codec's.
"""

from __future__ import annotations

from collections.abc import Mapping

import graspkit
from graspkit import BaseRepresentation, CodecContext, FieldSpec, GraspSet
from graspkit.core import Array

RENAMED: dict[str, str] = {"uv": "p", "closing": "n_x", "z": "d", "opening": "w", "tilt": "phi"}
"""This representation's field -> the ``monograsp`` field it renames."""


class KeypointDepthRepresentation(BaseRepresentation):
    """Grasp as {uv (2,) px: visible contact pixel; closing (3,) camera: unit closing direction;
    z () m: camera depth of the contact; opening () m: width; tilt () rad in [0, pi]: dihedral
    angle to the platform} — MonoGraspNet's parameters (see ``graspkit_monograsp``)."""

    name = "keypoint_depth"
    output_frame = "base"
    fields = (
        FieldSpec("uv", (2,), "px", "pixel", "pixel (u, v) of the visible contact", role="keypoint"),
        FieldSpec("closing", (3,), "1", "camera", "unit closing direction", role="closing_direction"),
        FieldSpec("z", (), "m", "camera", "camera z-depth of the visible contact", role="depth"),
        FieldSpec("opening", (), "m", "none", "contact-to-contact width", role="width"),
        FieldSpec("tilt", (), "rad", "base", "dihedral angle gripper plane / platform", role="angle"),
    )

    def __init__(self) -> None:
        self._mono = graspkit.get_representation("monograsp")

    def _to_mono(self, fields: Mapping[str, Array]) -> dict[str, Array]:
        checked, _ = self.check_fields(fields)
        return {RENAMED[k]: v for k, v in checked.items()}

    def encode(self, grasps: GraspSet, context: CodecContext) -> dict[str, Array]:
        mono = self._mono.encode(grasps, context)
        return {ours: mono[theirs] for ours, theirs in RENAMED.items()}

    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        return self._mono.decode(self._to_mono(fields), context)

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        return self._mono.representable_mask(grasps, context)

    def degenerate_mask(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        return self._mono.degenerate_mask(self._to_mono(fields), context)
