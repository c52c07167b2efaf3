"""Slow, obviously-correct MonoGraspNet codec: one grasp at a time, plain numpy float64.

Written straight from the equations of Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single
RGB Image" (ICRA 2023), as a test oracle for :class:`graspkit_monograsp.MonoGraspRepresentation`.
It deliberately avoids the vectorised code's closed form: ``n_y`` is found the way the paper
states the problem -- two linear constraints ``n_y . n_x = 0`` and ``n_y . n = cos phi`` plus
``|n_y| = 1`` -- by writing the solution line of the linear pair as ``y0 + t k`` (``y0`` the
minimum-norm solution, ``k = n_x x n`` its direction) and solving the quadratic ``|y0 + t k|^2 = 1``
for ``t``; the root whose approach ``n_z = n_x x n_y`` satisfies ``n_z . n < 0`` is kept.

The clamp rule is applied in the paper's own terms: ``phi`` is clipped to ``[0, pi]`` and then
``cos phi`` to ``[-sqrt(1 - (n_x . n)^2), +sqrt(1 - (n_x . n)^2)]``.

Not for production: no batching, no torch, minimal validation.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from graspkit.core.errors import DegenerateGraspError, InfeasibleAngleError, UnrepresentableGraspError
from graspkit.core.grasps import GraspSet
from graspkit.core.representation import CodecContext

__all__ = ["decode_reference", "encode_reference"]


def decode_reference(fields: Mapping[str, object], context: CodecContext, *, min_sin: float = 1e-6) -> GraspSet:
    """Per-grasp decoding of MonoGraspNet fields into a float64 numpy ``GraspSet`` (base frame).

    Args:
        fields: ``n_x (N, 3)`` camera frame, ``p (N, 2)`` px, ``d (N,)`` m, ``w (N,)`` m,
            ``phi (N,)`` rad (numpy or torch; converted to float64 numpy).
        context: intrinsics, ``T_base_from_cam``, platform normal, gripper and angle policy.
        min_sin: degeneracy threshold on ``sqrt(1 - (n_x . n)^2)``.
    """
    f = {k: np.asarray(_np(v), dtype=np.float64) for k, v in fields.items()}
    K = context.intrinsics.K
    T = np.asarray(_np(context.T_base_from_cam), dtype=np.float64)
    n = np.asarray(_np(context.platform_normal), dtype=np.float64)
    R_bc, t_bc = T[:3, :3], T[:3, 3]
    poses, contacts = [], []
    for i in range(f["d"].shape[0]):
        u_px, v_px = f["p"][i]
        d, w, phi = f["d"][i], f["w"][i], f["phi"][i]
        n_x_cam = f["n_x"][i] / np.linalg.norm(f["n_x"][i])
        # P1 = d K^-1 [u, v, 1]^T ; P2 = P1 + w n_x (camera frame)
        P1_cam = d * np.linalg.solve(K, np.array([u_px, v_px, 1.0]))
        P2_cam = P1_cam + w * n_x_cam
        # to the base frame
        P1 = R_bc @ P1_cam + t_bc
        P2 = R_bc @ P2_cam + t_bc
        n_x = R_bc @ n_x_cam
        P_c = (P1 + P2) / 2.0
        # feasibility |cos phi| <= sqrt(1 - (n_x . n)^2)
        sin_xn = np.sqrt(max(1.0 - float(n_x @ n) ** 2, 0.0))
        if sin_xn < min_sin:
            raise DegenerateGraspError(f"decode_reference: n_x parallel to n at index {i}")
        if context.angle_policy == "raise" and not (-1e-8 <= phi <= np.pi + 1e-8):
            raise InfeasibleAngleError(f"decode_reference: phi outside [0, pi] at index {i}")
        cos_phi = np.cos(min(max(phi, 0.0), np.pi))
        if abs(cos_phi) > sin_xn:
            if context.angle_policy == "raise" and abs(cos_phi) > sin_xn * (1 + 1e-8):
                raise InfeasibleAngleError(f"decode_reference: infeasible phi at index {i}")
            cos_phi = np.sign(cos_phi) * sin_xn
        # n_y . n_x = 0, n_y . n = cos phi: solutions y0 + t k
        A = np.stack([n_x, n])
        b = np.array([0.0, cos_phi])
        y0 = A.T @ np.linalg.solve(A @ A.T, b)  # minimum-norm solution
        k = np.cross(n_x, n)
        # |y0 + t k|^2 = 1  ->  (k.k) t^2 + 2 (y0.k) t + (y0.y0 - 1) = 0
        qa, qb, qc = k @ k, 2.0 * (y0 @ k), y0 @ y0 - 1.0
        disc = max(qb * qb - 4.0 * qa * qc, 0.0)  # >= 0 up to rounding after the clamp
        roots = [(-qb + sgn * np.sqrt(disc)) / (2.0 * qa) for sgn in (1.0, -1.0)]
        candidates = [y0 + t * k for t in roots]
        # keep the solution whose approach n_z = n_x x n_y points towards the platform
        n_y = min(candidates, key=lambda y: float(np.cross(n_x, y) @ n))
        n_z = np.cross(n_x, n_y)
        G = np.eye(4)
        G[:3, :3] = np.column_stack([n_x, n_y, n_z])
        G[:3, 3] = P_c - context.gripper.contact_depth * n_z  # hand-base origin behind the contacts
        poses.append(G)
        contacts.append(np.stack([P1, P2]))
    N = f["d"].shape[0]
    return GraspSet(
        poses=np.array(poses).reshape(N, 4, 4),
        widths=f["w"],
        frame="base",
        contacts=np.array(contacts).reshape(N, 2, 3),
        gripper=context.gripper,
    )


def encode_reference(grasps: GraspSet, context: CodecContext, *, approach_tol: float = 1e-6) -> dict[str, np.ndarray]:
    """Per-grasp encoding of ``grasps`` (``"base"`` or ``"camera"`` frame) into float64 numpy fields."""
    K = context.intrinsics.K
    T_base_from_cam = np.asarray(_np(context.T_base_from_cam), dtype=np.float64)
    T_cam_from_base = np.linalg.inv(T_base_from_cam)
    n = np.asarray(_np(context.platform_normal), dtype=np.float64)
    poses = np.asarray(_np(grasps.poses), dtype=np.float64)
    widths = np.asarray(_np(grasps.widths), dtype=np.float64)
    out: dict[str, list] = {"n_x": [], "p": [], "d": [], "w": [], "phi": []}
    for i in range(poses.shape[0]):
        G_base = poses[i] if grasps.frame == "base" else T_base_from_cam @ poses[i]
        G_cam = T_cam_from_base @ G_base
        x_cam, z_cam, t_cam = G_cam[:3, 0], G_cam[:3, 2], G_cam[:3, 3]
        P1 = t_cam + context.gripper.contact_depth * z_cam - widths[i] / 2.0 * x_cam
        if P1[2] <= 0 or G_base[:3, 2] @ n >= -approach_tol:
            raise UnrepresentableGraspError(f"encode_reference: grasp {i} cannot be encoded")
        uvw = K @ P1
        out["p"].append(uvw[:2] / uvw[2])
        out["d"].append(P1[2])
        out["n_x"].append(x_cam)
        out["w"].append(widths[i])
        out["phi"].append(np.arccos(np.clip(G_base[:3, 1] @ n, -1.0, 1.0)))
    N = poses.shape[0]
    shapes = {"n_x": (N, 3), "p": (N, 2), "d": (N,), "w": (N,), "phi": (N,)}
    return {k: np.array(v, dtype=np.float64).reshape(shapes[k]) for k, v in out.items()}


def _np(x):
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return x
