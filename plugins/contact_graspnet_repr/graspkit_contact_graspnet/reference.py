"""Slow, obviously-correct reference of the Contact-GraspNet codec (roma's ``*_naive`` style).

One Python loop per grasp, plain numpy float64 (``np.cross``, ``np.linalg.norm``,
``np.linalg.inv``), written straight from ``build_6d_grasp`` of NVlabs/contact_graspnet.
It shares no code path with :mod:`graspkit_contact_graspnet.codec` (no ``se3`` helpers, no
``ParallelJawGripper.contact_points``, no ``CodecContext.grasps_in``), so tests and benchmarks can
compare the two. It checks only what it needs to compute: it is not a validator.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from graspkit.core.arrays import Array, to_numpy
from graspkit.core.errors import ContextError, DegenerateGraspError, FrameError
from graspkit.core.grasps import GraspSet
from graspkit.core.representation import CodecContext

__all__ = ["decode_reference", "encode_reference"]


def decode_reference(fields: Mapping[str, Array], context: CodecContext, *, min_sin_angle: float = 1e-3) -> GraspSet:
    """Fields ``{P1, n_x, n_z, w}`` (camera frame) -> float64 numpy GraspSet in ``"camera"``.

    Per grasp ``i``::

        b = n_x / |n_x|;  a = n_z / |n_z|
        a = a - (a . b) b;  a = a / |a|         (DegenerateGraspError if |a| < min_sin_angle first)
        y = (a x b) / |a x b|
        T = [[b, y, a, P1 + w/2 b - d a], [0, 0, 0, 1]]   with d = gripper.contact_depth
        contacts = [P1, P1 + w b]
    """
    P1 = np.asarray(to_numpy(fields["P1"]), dtype=np.float64)
    n_x = np.asarray(to_numpy(fields["n_x"]), dtype=np.float64)
    n_z = np.asarray(to_numpy(fields["n_z"]), dtype=np.float64)
    w = np.asarray(to_numpy(fields["w"]), dtype=np.float64)
    d = context.gripper.contact_depth
    poses, contacts = [], []
    for i in range(len(P1)):
        b = n_x[i] / np.linalg.norm(n_x[i])
        a = n_z[i] / np.linalg.norm(n_z[i])
        a = a - np.dot(a, b) * b
        if np.linalg.norm(a) < min_sin_angle:
            raise DegenerateGraspError(f"decode_reference: n_z parallel to n_x at index {i}")
        a = a / np.linalg.norm(a)
        y = np.cross(a, b)
        y = y / np.linalg.norm(y)
        T = np.eye(4)
        T[:3, 0] = b
        T[:3, 1] = y
        T[:3, 2] = a
        T[:3, 3] = P1[i] + w[i] / 2.0 * b - d * a
        poses.append(T)
        contacts.append([P1[i], P1[i] + w[i] * b])
    return GraspSet(
        poses=np.array(poses).reshape(-1, 4, 4),
        widths=w,
        frame="camera",
        contacts=np.array(contacts).reshape(-1, 2, 3),
        gripper=context.gripper,
    )


def encode_reference(grasps: GraspSet, context: CodecContext) -> dict[str, np.ndarray]:
    """GraspSet (``"camera"`` or ``"base"``) -> float64 numpy fields ``{P1, n_x, n_z, w}``.

    Per grasp ``i`` with pose ``T`` in the camera frame (``T = inv(T_base_from_cam) @ T_base``
    for base-frame grasps)::

        n_x = T[:3, 0];  n_z = T[:3, 2];  w = widths[i]
        P1  = T[:3, 3] + d n_z - (w / 2) n_x       (the contact at gripper x = -w/2, z = d)
    """
    if grasps.frame == "camera":
        T_cam_from_frame = np.eye(4)
    elif grasps.frame == "base":
        if context.T_base_from_cam is None:
            raise ContextError("encode_reference: base-frame grasps need T_base_from_cam")
        T_cam_from_frame = np.linalg.inv(np.asarray(to_numpy(context.T_base_from_cam), dtype=np.float64))
    else:
        raise FrameError(f"encode_reference: unsupported frame {grasps.frame!r}")
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64)
    widths = np.asarray(to_numpy(grasps.widths), dtype=np.float64)
    d = context.gripper.contact_depth
    P1, n_x, n_z = [], [], []
    for i in range(len(poses)):
        T = T_cam_from_frame @ poses[i]
        x, z, t = T[:3, 0], T[:3, 2], T[:3, 3]
        P1.append(t + d * z - widths[i] / 2.0 * x)
        n_x.append(x)
        n_z.append(z)
    return {
        "P1": np.array(P1).reshape(-1, 3),
        "n_x": np.array(n_x).reshape(-1, 3),
        "n_z": np.array(n_z).reshape(-1, 3),
        "w": widths.copy(),
    }
