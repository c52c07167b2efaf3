"""{c, q, w}: contact-baseline centre, XYZW unit quaternion of the gripper rotation, width."""

from __future__ import annotations

from collections.abc import Mapping

from graspkit import BaseRepresentation, CodecContext, FieldSpec, GraspSet, se3
from graspkit.core import Array
from graspkit.core import array_namespace as namespace


def rotmat_to_quat_xyzw(R: Array) -> Array:
    """``(..., 3, 3)`` rotations -> ``(..., 4)`` XYZW unit quaternions with ``w >= 0``.

    graspkit's :func:`graspkit.core.se3.rotmat_to_quat_wxyz` (WXYZ, scalar first, ``w >= 0``)
    with the scalar moved last.
    """
    q = se3.rotmat_to_quat_wxyz(R)
    return namespace(q).concat([q[..., 1:], q[..., :1]], axis=-1)


def quat_xyzw_to_rotmat(q: Array) -> Array:
    """``(..., 4)`` XYZW quaternions (normalised here) -> ``(..., 3, 3)`` rotations, via
    :func:`graspkit.core.se3.quat_wxyz_to_rotmat` with the scalar moved first."""
    return se3.quat_wxyz_to_rotmat(namespace(q).concat([q[..., 3:], q[..., :3]], axis=-1))


class QuaternionRepresentation(BaseRepresentation):
    """Grasp as {c (3,) m camera: contact-baseline centre; q (4,) XYZW camera: rotation of the
    canonical gripper frame, w >= 0 hemisphere; w () m: width}."""

    name = "quaternion"
    output_frame = "camera"
    fields = (
        FieldSpec("c", (3,), "m", "camera", "midpoint of the two contacts"),
        FieldSpec("q", (4,), "1", "camera", "XYZW unit quaternion of the gripper rotation"),
        FieldSpec("w", (), "m", "none", "contact-to-contact width", role="width"),
    )

    def encode(self, grasps: GraspSet, context: CodecContext) -> dict[str, Array]:
        g = context.grasps_in(grasps, "camera", self.name)
        return {"c": g.centers(context.gripper), "q": rotmat_to_quat_xyzw(g.rotations), "w": g.widths}

    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        f, _ = self.check_fields(fields)
        R = quat_xyzw_to_rotmat(f["q"])
        t = f["c"] - context.gripper.contact_depth * R[:, :, 2]
        return GraspSet(se3.pose_from_rotmat_translation(R, t), f["w"], "camera", gripper=context.gripper)
