"""The MonoGraspNet grasp representation ``{n_x, p, d, w, phi}`` (vectorised, numpy and torch).

Source: Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single RGB Image" (ICRA 2023),
Sec. III (grasp representation and pose recovery). No official code is public; this module is
written from the paper's equations (see ``/work/shared/REFERENCES.md``) and checked against the
slow per-grasp transcription in :mod:`graspkit_monograsp.reference`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from graspkit.core import se3
from graspkit.core._array import Array, default_atol, eps_for, is_torch, namespace, to_numpy
from graspkit.core.errors import (
    ConfigError,
    DegenerateGraspError,
    FieldError,
    InfeasibleAngleError,
    UnrepresentableGraspError,
    format_indices,
)
from graspkit.core.grasps import GraspSet
from graspkit.core.representation import BaseRepresentation, CodecContext, Fields, FieldSpec

__all__ = ["MonoGraspRepresentation"]

_WHO = "monograsp"


class MonoGraspRepresentation(BaseRepresentation):
    """MonoGraspNet representation: closing axis, visible-contact pixel and depth, width, angle.

    Source: Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single RGB Image" (ICRA 2023).

    Fields (batched, ``N`` grasps; numpy or torch, float32 or float64):

    ========  ========  =====  =======  ==========================================================
    name      shape     units  frame    meaning
    ========  ========  =====  =======  ==========================================================
    ``n_x``   ``(N,3)`` 1      camera   unit closing direction, from ``P1`` towards ``P2``; in the
                                        paper ``n_x = -v*`` with ``v*`` the *outward* surface normal
                                        at ``P1`` (OpenCV camera frame)
    ``p``     ``(N,2)`` px     pixel    ``(u, v)`` = (column, row) of the visible contact ``P1``;
                                        centre of the top-left pixel is ``(0, 0)``; not required to
                                        lie inside the image
    ``d``     ``(N,)``  m      camera   camera-frame **z-depth** of ``P1`` (not the ray length),
                                        ``P1 = d K^-1 [u, v, 1]^T``; must be ``> 0``
    ``w``     ``(N,)``  m      none     opening width ``|P1 - P2|``, ``0 <= w <= gripper.max_width``
    ``phi``   ``(N,)``  rad    base     dihedral angle in ``[0, pi]`` between the gripper plane
                                        (spanned by closing ``x`` and approach ``z``; normal ``y``)
                                        and the platform plane: ``cos phi = n_y . n``, with ``n`` =
                                        ``context.platform_normal`` (base frame)
    ========  ========  =====  =======  ==========================================================

    Decoding (the paper's pose recovery), all in metres:

    1. ``P1 = d K^-1 [u, v, 1]^T`` and ``P2 = P1 + w n_x`` in the camera frame;
    2. ``P1*, P2*, n_x`` mapped to the base frame with ``context.T_base_from_cam``;
       ``P_c = (P1* + P2*) / 2``;
    3. ``n_y`` solves ``n_y . n_x = 0``, ``n_y . n = cos phi``, ``|n_y| = 1``; of the two
       solutions the one whose approach ``n_z = n_x x n_y`` points *towards* the platform
       (``n_z . n < 0``) is kept. Closed form: with ``c = n_x . n``, ``s = sqrt(1 - c^2)``
       (computed as ``|n - c n_x|``), ``u = (n - c n_x) / s`` and ``v = n_x x u`` (an orthonormal
       basis of the plane normal to ``n_x``, with ``u . n = s`` and ``v . n = 0``),
       ``alpha = cos(phi) / s``, ``beta = +sqrt(1 - alpha^2)``:
       ``n_y = alpha u + beta v`` and ``n_z = alpha v - beta u`` (so ``n_z . n = -beta s <= 0``);
    4. ``R = [n_x, n_y, n_z]`` (columns, base frame; right-handed, ``y = z x x`` as in the
       canonical gripper frame). The paper's ``G = [R, P_c]`` has its origin at the contact
       centre; graspkit's canonical pose puts the origin at the hand base,
       ``t = P_c - gripper.contact_depth * n_z``.

    The result is a ``GraspSet(frame="base", gripper=context.gripper)`` whose ``contacts`` are
    ``[P1*, P2*]``; poses are exactly the canonical ones (``contacts == grasps.contact_points()``).

    Infeasible angles: a unit ``n_y`` exists only for ``|cos phi| <= s``, i.e. ``phi`` in
    ``[acos s, pi - acos s]``. With ``context.angle_policy == "clamp"`` (default) the decoder first
    clips ``phi`` to ``[0, pi]`` and then ``alpha`` to ``[-1, 1]`` -- equivalently ``cos phi`` to
    ``[-s, s]``, i.e. ``phi`` to the *nearest feasible angle*; the clamped grasp's approach is then
    horizontal (``beta = 0``, ``n_z . n = 0``). With ``"raise"`` an :class:`InfeasibleAngleError`
    names the offending indices; values outside by no more than the dtype's structural tolerance
    (``default_atol``: 1e-8 float64, 1e-4 float32, in ``phi`` resp. ``alpha``) are rounding and are
    clipped silently under both policies.

    Gradients (torch): decoding is differentiable in ``n_x, p, d, w, phi``. ``beta`` is computed
    as ``sqrt(max((1 - alpha)(1 + alpha), eps^2))`` (``eps`` of the dtype), so gradients stay
    finite at and beyond the feasibility boundary (zero through the clipped quantities, as for
    any clamp); the value differs from the exact one by at most ``eps``.

    Degenerate grasps: for ``n_x`` parallel to ``n`` the constraints do not determine ``n_y``.
    Decoding raises :class:`DegenerateGraspError` when ``s < min_sin`` (a constructor option);
    :meth:`degenerate_mask` lets a pipeline filter such fields beforehand.

    Encoding is the exact inverse: grasps (``"camera"`` or ``"base"`` frame) are expressed in the
    camera frame, ``P1 = contact_points(context.gripper)[:, 0]`` (the ``-x`` finger contact) is
    projected, ``n_x`` is the camera-frame closing axis and ``phi = atan2(|y x n|, y . n)`` from the
    base-frame ``y`` axis (accurate near 0 and pi). By convention ``P1`` is the *visible* contact:
    the dataset orients each grasp (``GraspSet.swap_fingers``) so that its ``-x`` contact is the one
    seen by the camera; the codec does not check visibility (it has no depth image). Grasps that
    approach upwards or horizontally (``a . n >= -approach_tol``), whose closing axis is
    degenerate (``s < min_sin``) or whose ``P1`` is not in front of the camera (``d <= 0``) raise
    :class:`UnrepresentableGraspError`; :meth:`representable_mask` tells them apart beforehand.
    Encoding the finger-swapped twin of a grasp gives different fields (other contact, ``-n_x``,
    ``pi - phi``) that decode to the twin: the representation is not swap-invariant.

    Args:
        min_sin: degeneracy threshold on ``s = |n_x x n|`` (sine of the angle between closing
            axis and platform normal), default ``1e-6``. Below it ``u = (n - c n_x) / s``
            amplifies rounding of ``n_x`` by ``1/s`` (``2e-10`` rad at float64, ``0.06`` rad at
            float32 for ``s = 1e-6``), so this is the smallest value at which the division is
            still meaningful. It guards the arithmetic, not the conditioning: ``n_y`` moves by
            about ``delta / s`` for an error ``delta`` in ``n_x``, so a pipeline decoding network
            predictions may want a larger value (e.g. ``0.05``).
        approach_tol: encoding requires ``approach . n < -approach_tol`` (default ``1e-6``).

    Raises:
        ConfigError: ``min_sin`` not in ``(0, 1)`` or ``approach_tol`` negative.

    Example:
        >>> import numpy as np
        >>> from graspkit.testing import random_tabletop_grasps, tabletop_context
        >>> ctx = tabletop_context()
        >>> grasps = random_tabletop_grasps(4, np.random.default_rng(0), ctx)
        >>> rep = MonoGraspRepresentation()
        >>> fields = rep.encode(grasps, ctx)
        >>> sorted(fields), fields["n_x"].shape
        (['d', 'n_x', 'p', 'phi', 'w'], (4, 3))
        >>> back = rep.decode(fields, ctx)
        >>> bool(np.allclose(back.poses, grasps.poses))
        True
    """

    name = "monograsp"
    output_frame = "base"
    fields = (
        FieldSpec(
            "n_x",
            (3,),
            "1",
            "camera",
            "unit closing direction P1 -> P2 (= minus the outward normal at P1)",
            role="closing_direction",
        ),
        FieldSpec("p", (2,), "px", "pixel", "pixel (u, v) of the visible contact P1", role="keypoint"),
        FieldSpec("d", (), "m", "camera", "camera z-depth of P1", role="depth"),
        FieldSpec("w", (), "m", "none", "opening width |P1 - P2|", role="width"),
        FieldSpec(
            "phi", (), "rad", "base", "dihedral angle in [0, pi] between gripper plane and platform", role="angle"
        ),
    )

    def __init__(self, *, min_sin: float = 1e-6, approach_tol: float = 1e-6) -> None:
        if not 0.0 < float(min_sin) < 1.0:
            raise ConfigError(f"{_WHO}: min_sin must lie in (0, 1), got {min_sin!r}")
        if not float(approach_tol) >= 0.0:
            raise ConfigError(f"{_WHO}: approach_tol must be >= 0, got {approach_tol!r}")
        self.min_sin = float(min_sin)
        self.approach_tol = float(approach_tol)

    # ------------------------------------------------------------------ decode
    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        """Recover base-frame grasps from MonoGraspNet fields (see the class docstring).

        Args:
            fields: ``{"n_x": (N, 3), "p": (N, 2), "d": (N,), "w": (N,), "phi": (N,)}``; the
                backend and dtype of ``n_x`` are used for everything.
            context: needs ``intrinsics`` and ``T_base_from_cam``; uses ``platform_normal``,
                ``gripper`` and ``angle_policy``.

        Returns:
            ``GraspSet`` in the ``"base"`` frame with ``contacts = [P1*, P2*]`` and
            ``gripper = context.gripper``.

        Raises:
            FieldError: missing/unknown field, ``n_x`` not unit (tolerance 1e-3), ``d <= 0``.
            ShapeError, NonFiniteError: bad shapes, NaN or inf.
            ContextError: no intrinsics or no ``T_base_from_cam`` in ``context``.
            DegenerateGraspError: ``n_x`` (base) within ``min_sin`` of parallel to ``n``.
            InfeasibleAngleError: ``angle_policy == "raise"`` and ``phi`` infeasible.
            WidthError: ``w < 0`` or ``w > gripper.max_width``.
        """
        f, n_x, nrm, T = self._prepare(fields, context)
        intrinsics = context.require_intrinsics(_WHO)
        xp = namespace(n_x)
        s, u = _plane_basis(n_x, nrm)
        self._raise_degenerate(s)
        alpha = self._alpha(f["phi"], s, context.angle_policy)
        q = (1.0 - alpha) * (1.0 + alpha)
        tiny = eps_for(q) ** 2
        beta = xp.sqrt(xp.where(q > tiny, q, xp.full_like(q, tiny)))
        v = se3.cross(n_x, u)
        n_y = alpha[:, None] * u + beta[:, None] * v
        n_z = alpha[:, None] * v - beta[:, None] * u

        w = f["w"]
        P1 = se3.transform_points(T, intrinsics.unproject(f["p"], f["d"]))
        P2 = P1 + w[:, None] * n_x
        centre = (P1 + P2) / 2.0
        t = centre - context.gripper.contact_depth * n_z
        poses = se3.pose_from_rotmat_translation(se3.rotmat_from_columns(n_x, n_y, n_z), t)
        return GraspSet(
            poses=poses, widths=w, frame="base", contacts=xp.stack([P1, P2], axis=1), gripper=context.gripper
        )

    def degenerate_mask(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        """``(N,)`` bool (fields' backend and device): True where :meth:`decode` would raise
        :class:`DegenerateGraspError`, i.e. ``s = |n_x x n| < min_sin`` with ``n_x`` in the base
        frame. Validates the fields like :meth:`decode` (needs ``T_base_from_cam``)."""
        _, n_x, nrm, _ = self._prepare(fields, context)
        s, _ = _plane_basis(n_x, nrm)
        return s < self.min_sin

    def phi_range(self, fields: Mapping[str, Array], context: CodecContext) -> tuple[Array, Array]:
        """Feasible ``phi`` interval ``([acos s, pi - acos s])`` per grasp, from ``n_x`` alone.

        Returns:
            ``(phi_min (N,), phi_max (N,))`` radians; the clamp rule maps ``phi`` to the nearest
            point of this interval. Degenerate grasps give ``(~pi/2, ~pi/2)``.
        """
        _, n_x, nrm, _ = self._prepare(fields, context)
        xp = namespace(n_x)
        s, _ = _plane_basis(n_x, nrm)
        lo = xp.acos(xp.clip(s, 0.0, 1.0))
        return lo, math.pi - lo

    # ------------------------------------------------------------------ encode
    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        """MonoGraspNet fields of ``grasps`` (frame ``"camera"`` or ``"base"``).

        Args:
            grasps: the grasps; their backend and dtype are kept.
            context: needs ``intrinsics`` and ``T_base_from_cam``; uses ``platform_normal`` and
                ``gripper`` (for ``contact_depth``).

        Returns:
            ``{"n_x": (N, 3), "p": (N, 2), "d": (N,), "w": (N,), "phi": (N,)}`` (new arrays, no
            views of ``grasps``).

        Raises:
            UnrepresentableGraspError: naming the indices of grasps that approach upwards or
                horizontally, have a degenerate closing axis, or whose ``P1`` is behind the camera.
            ContextError, FrameError: missing intrinsics / ``T_base_from_cam``, unknown frame.
        """
        cam, base, p, d, nrm = self._encode_parts(grasps, context)
        up, degenerate, behind = (to_numpy(m) for m in self._unrepresentable(base, d, nrm))
        problems = [
            (up, f"approach does not point towards the platform (a . n >= -{self.approach_tol:g})"),
            (degenerate, f"closing axis parallel to the platform normal (|x x n| < {self.min_sin:g})"),
            (behind, "contact P1 is not in front of the camera (d <= 0)"),
        ]
        msgs = [f"{why} at indices {format_indices(m)}" for m, why in problems if m.any()]
        if msgs:
            raise UnrepresentableGraspError(f"{_WHO}: cannot encode grasps: " + "; ".join(msgs))
        xp = namespace(cam.poses)
        y = base.rotations[:, :, 1]
        phi = xp.atan2(se3.vector_norm(se3.cross(y, nrm)), se3.dot(y, nrm))
        return {
            "n_x": _copy(cam.closing),
            "p": p,
            "d": d,
            "w": _copy(cam.widths),
            "phi": phi,
        }

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool (grasps' backend and device): True where :meth:`encode` accepts the grasp
        (approach towards the platform, closing axis not degenerate, ``P1`` in front of the camera)."""
        _, base, _, d, nrm = self._encode_parts(grasps, context)
        up, degenerate, behind = self._unrepresentable(base, d, nrm)
        return ~(up | degenerate | behind)

    # ------------------------------------------------------------------ helpers
    def _prepare(self, fields: Mapping[str, Array], context: CodecContext):
        """Validated fields, unit base-frame ``n_x``, platform normal and ``T_base_from_cam``."""
        f, _ = self.check_fields(fields)
        n_x_cam = f["n_x"]
        self.check_unit(n_x_cam, "n_x")
        n_x_cam = se3.normalize(n_x_cam)
        xp = namespace(n_x_cam)
        bad_d = f["d"] <= 0.0
        if bool(xp.any(bad_d)):
            raise FieldError(
                f"{_WHO}.d: depth must be > 0 (P1 in front of the camera) at indices {format_indices(to_numpy(bad_d))}"
            )
        T = context.T_base_from_cam_like(n_x_cam, _WHO)
        n_x = se3.transform_directions(T, n_x_cam)
        nrm = context.platform_normal_like(n_x_cam)
        return f, n_x, nrm, T

    def _raise_degenerate(self, s: Array) -> None:
        bad = to_numpy(s < self.min_sin)
        if bad.any():
            raise DegenerateGraspError(
                f"{_WHO}: closing direction n_x is parallel to the platform normal (|n_x x n| < {self.min_sin:g}), "
                f"n_y is undetermined, at indices {format_indices(bad)}; filter with degenerate_mask()"
            )

    def _alpha(self, phi: Array, s: Array, policy: str) -> Array:
        """``alpha = cos(phi) / s`` after the clamp rule (or the raise check)."""
        xp = namespace(phi)
        tol = default_atol(phi)
        if policy == "raise":
            out = to_numpy((phi < -tol) | (phi > math.pi + tol))
            if out.any():
                raise InfeasibleAngleError(f"{_WHO}.phi: outside [0, pi] at indices {format_indices(out)}")
        alpha = xp.cos(xp.clip(phi, 0.0, math.pi)) / s
        if policy == "raise":
            infeasible = to_numpy(xp.abs(alpha) > 1.0 + tol)
            if infeasible.any():
                raise InfeasibleAngleError(
                    f"{_WHO}.phi: infeasible angle, |cos phi| > sqrt(1 - (n_x . n)^2) (no unit n_y), at indices "
                    f"{format_indices(infeasible)}; feasible range is [acos s, pi - acos s] (see phi_range())"
                )
        return xp.clip(alpha, -1.0, 1.0)

    def _encode_parts(self, grasps: GraspSet, context: CodecContext):
        if not isinstance(grasps, GraspSet):
            raise FieldError(f"{_WHO}: encode expects a GraspSet, got {type(grasps).__name__}")
        intrinsics = context.require_intrinsics(_WHO)
        cam = context.grasps_in(grasps, "camera", _WHO)
        base = context.grasps_in(grasps, "base", _WHO)
        P1 = cam.contact_points(context.gripper)[:, 0]
        p, d = intrinsics.project_with_depth(P1)
        return cam, base, p, d, context.platform_normal_like(cam.poses)

    def _unrepresentable(self, base: GraspSet, d: Array, nrm: Array):
        """``(N,)`` bool masks in the grasps' backend: (approach not towards the platform,
        degenerate closing axis, ``P1`` not in front of the camera)."""
        up = se3.dot(base.approach, nrm) >= -self.approach_tol
        s, _ = _plane_basis(base.closing, nrm)
        return up, s < self.min_sin, d <= 0.0


def _plane_basis(n_x: Array, nrm: Array) -> tuple[Array, Array]:
    """``s = |n - (n . n_x) n_x| = sqrt(1 - (n_x . n)^2)`` ``(N,)`` and ``u = (n - (n . n_x) n_x) / s``
    ``(N, 3)`` for unit ``n_x (N, 3)`` and unit ``nrm (3,)``; ``u`` is meaningful only where
    ``s > 0`` (callers check ``min_sin`` before using it)."""
    xp = namespace(n_x)
    c = se3.dot(n_x, nrm)
    perp = nrm - c[:, None] * n_x
    s = se3.vector_norm(perp)
    safe = xp.where(s > 0.0, s, xp.ones_like(s))
    return s, perp / safe[:, None]


def _copy(x: Array) -> Array:
    """A copy of ``x`` that keeps the torch autograd graph (so fields never alias grasp arrays)."""
    return x.clone() if is_torch(x) else x.copy()
