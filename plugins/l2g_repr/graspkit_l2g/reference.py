"""Slow, per-grasp L2G codec written straight from the equations (plain numpy, float64).

Independent of the vectorised :mod:`graspkit_l2g.codec` path (no graspkit.se3 helpers, one
Python loop iteration per grasp); used by the tests and the benchmark to check it. Same
conventions, tolerances and errors as :class:`graspkit_l2g.codec.L2GRepresentation`,
always computed in float64 (tolerance 1e-8).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from graspkit.core.arrays import to_numpy
from graspkit.core.errors import (
    ContextError,
    DegenerateGraspError,
    FrameError,
    InfeasibleAngleError,
    UnrepresentableGraspError,
)
from graspkit.core.grasps import GraspSet
from graspkit.core.representation import CodecContext

TOL = 1e-8
"""Degeneracy / sign tolerance of the float64 reference (same as the codec's float64 one)."""


def _axes_reference(c1: np.ndarray, c2: np.ndarray, up: np.ndarray, i: int, error: type[Exception]):
    """getOrientation2's X, tY, tZ for one contact pair (raises ``error`` naming grasp ``i``)."""
    centre = (c1 + c2) / 2.0
    if math.dist(c1.tolist(), c2.tolist()) <= TOL:
        raise error(f"l2g reference: zero width at index {i}")
    X = (c1 - centre) / np.linalg.norm(c1 - centre)
    if float(X @ up) <= 0.0:
        X = -X
    tY = np.cross(up, X)
    n = np.linalg.norm(tY)
    if n <= TOL:
        raise error(f"l2g reference: contact axis parallel to the platform normal at index {i}")
    tY = tY / n
    tZ = np.cross(X, tY)
    return centre, X, tY, tZ


def decode_reference(fields: Mapping[str, np.ndarray], context: CodecContext) -> GraspSet:
    """L2G fields -> float64 numpy GraspSet in ``"base"``, one grasp at a time.

    Args:
        fields: ``{"P1": (N, 3), "P2": (N, 3), "phi": (N,)}``, base frame, m / rad.
        context: ``platform_normal``, ``gripper``, ``angle_policy``.
    """
    P1 = np.asarray(to_numpy(fields["P1"]), dtype=np.float64)
    P2 = np.asarray(to_numpy(fields["P2"]), dtype=np.float64)
    phis = np.asarray(to_numpy(fields["phi"]), dtype=np.float64)
    up = np.asarray(context.platform_normal, dtype=np.float64)
    depth = context.gripper.contact_depth
    poses, widths = [], []
    for i in range(len(phis)):
        c1, c2, phi = P1[i], P2[i], float(phis[i])
        if not 0.0 <= phi <= math.pi:
            if context.angle_policy == "raise":
                raise InfeasibleAngleError(f"l2g reference: phi = {phi} outside [0, pi] at index {i}")
            phi = min(max(phi, 0.0), math.pi)
        centre, _X, tY, tZ = _axes_reference(c1, c2, up, i, DegenerateGraspError)
        Z = math.cos(phi) * tY + math.sin(phi) * tZ
        a = -Z
        w = float(np.linalg.norm(c2 - c1))
        x = (c2 - c1) / w
        y = np.cross(a, x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = x, y, a
        T[:3, 3] = centre - depth * a
        poses.append(T)
        widths.append(w)
    return GraspSet(
        poses=np.array(poses).reshape(-1, 4, 4),
        widths=np.array(widths),
        frame="base",
        contacts=np.stack([P1, P2], axis=1),
        gripper=context.gripper,
    )


def encode_reference(grasps: GraspSet, context: CodecContext) -> dict[str, np.ndarray]:
    """GraspSet (``"base"`` or ``"camera"``) -> float64 numpy L2G fields, one grasp at a time."""
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64)
    widths = np.asarray(to_numpy(grasps.widths), dtype=np.float64)
    if grasps.frame == "camera":
        if context.T_base_from_cam is None:
            raise ContextError("l2g reference: camera-frame grasps need T_base_from_cam")
        T_base_from_cam = np.asarray(to_numpy(context.T_base_from_cam), dtype=np.float64)
        poses = np.array([T_base_from_cam @ T for T in poses]).reshape(-1, 4, 4)
    elif grasps.frame != "base":
        raise FrameError(f"l2g reference: cannot encode grasps in frame {grasps.frame!r}")
    up = np.asarray(context.platform_normal, dtype=np.float64)
    depth = context.gripper.contact_depth
    out_P1, out_P2, out_phi = [], [], []
    for i in range(len(widths)):
        R, t, w = poses[i, :3, :3], poses[i, :3, 3], widths[i]
        x, a = R[:, 0], R[:, 2]
        centre = t + depth * a
        c1 = centre - (w / 2.0) * x
        c2 = centre + (w / 2.0) * x
        _, _X, tY, tZ = _axes_reference(c1, c2, up, i, UnrepresentableGraspError)
        Z = -a
        cos_phi, sin_phi = float(Z @ tY), float(Z @ tZ)
        if sin_phi < -TOL:
            raise UnrepresentableGraspError(f"l2g reference: approach points away from the platform at index {i}")
        out_P1.append(c1)
        out_P2.append(c2)
        out_phi.append(math.atan2(max(sin_phi, 0.0), cos_phi))
    return {
        "P1": np.array(out_P1).reshape(-1, 3),
        "P2": np.array(out_P2).reshape(-1, 3),
        "phi": np.array(out_phi),
    }
