"""{c, q, w}: contact-baseline centre, XYZW unit quaternion of the gripper rotation, width."""

from __future__ import annotations

from collections.abc import Mapping

from graspkit import BaseRepresentation, CodecContext, FieldSpec, GraspSet, se3
from graspkit.core._array import Array, namespace


def rotmat_to_quat_xyzw(R: Array) -> Array:
    """``(N, 3, 3)`` rotations -> ``(N, 4)`` XYZW unit quaternions with ``w >= 0``.

    Uses the numerically stable largest-diagonal branch (Shepperd) for every matrix and
    selects per row, so it stays vectorised.
    """
    xp = namespace(R)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    # four candidate (unnormalised) quaternions, each accurate when its pivot is large
    cands = xp.stack(
        [
            xp.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1], 1.0 + tr], -1),
            xp.stack(
                [1.0 + m00 - m11 - m22, R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 2, 1] - R[:, 1, 2]], -1
            ),
            xp.stack(
                [R[:, 0, 1] + R[:, 1, 0], 1.0 - m00 + m11 - m22, R[:, 1, 2] + R[:, 2, 1], R[:, 0, 2] - R[:, 2, 0]], -1
            ),
            xp.stack(
                [R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1], 1.0 - m00 - m11 + m22, R[:, 1, 0] - R[:, 0, 1]], -1
            ),
        ],
        axis=1,
    )
    pivots = xp.stack([tr, m00, m11, m22], axis=-1)
    best = xp.argmax(pivots, axis=-1)
    q = xp.take_along_axis(cands, best[:, None, None] * xp.ones_like(cands[:, :1, :], dtype=best.dtype), axis=1)[:, 0]
    q = se3.normalize(q)
    return q * xp.where(q[:, 3:4] < 0, -1.0, 1.0)


def quat_xyzw_to_rotmat(q: Array) -> Array:
    """``(N, 4)`` XYZW quaternions (normalised here) -> ``(N, 3, 3)`` rotations."""
    xp = namespace(q)
    q = se3.normalize(q)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return xp.stack(
        [
            xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            xp.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            xp.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


class QuaternionRepresentation(BaseRepresentation):
    """Grasp as {c (3,) m camera: contact-baseline centre; q (4,) XYZW camera: rotation of the
    canonical gripper frame, w >= 0 hemisphere; w () m: width}."""

    name = "quaternion"
    output_frame = "camera"
    fields = (
        FieldSpec("c", (3,), "m", "camera", "midpoint of the two contacts"),
        FieldSpec("q", (4,), "1", "camera", "XYZW unit quaternion of the gripper rotation"),
        FieldSpec("w", (), "m", "none", "contact-to-contact width"),
    )

    def encode(self, grasps: GraspSet, context: CodecContext) -> dict[str, Array]:
        g = context.grasps_in(grasps, "camera", self.name)
        return {"c": g.centers(context.gripper), "q": rotmat_to_quat_xyzw(g.rotations), "w": g.widths}

    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        f, _ = self.check_fields(fields)
        R = quat_xyzw_to_rotmat(f["q"])
        t = f["c"] - context.gripper.contact_depth * R[:, :, 2]
        return GraspSet(se3.pose_from_rotmat_translation(R, t), f["w"], "camera", gripper=context.gripper)
