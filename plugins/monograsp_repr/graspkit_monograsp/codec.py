"""The MonoGraspNet grasp representation ``{n_x, p, d, w, phi}`` (vectorised, numpy and torch).

Source: Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single RGB Image" (ICRA 2023),
Sec. III (grasp representation and pose recovery). No official code is public; this module is
written from the paper's equations in Sec. III and checked against the
slow per-grasp transcription in :mod:`graspkit_monograsp.reference`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from graspkit.core import se3
from graspkit.core.arrays import Array, default_atol, eps_for, namespace, to_numpy
from graspkit.core.checks import check_finite, check_widths
from graspkit.core.errors import (
    ConfigError,
    DegenerateGraspError,
    FieldError,
    InfeasibleAngleError,
    UnrepresentableGraspError,
    format_indices,
)
from graspkit.core.fused import (
    CONTACTS,
    POSE,
    SCALAR,
    Out,
    check_out_fields,
    check_outs,
    columns,
    compiled_whole,
    evaluate,
    evaluate_checked,
    vector,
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
        compile: evaluate torch inputs with a ``torch.compile`` (inductor) fused kernel (default
            ``False``: eager). The first call per process and operation compiles (tens of seconds
            on a CPU); later calls, any batch size, reuse it. numpy inputs are unaffected.

    Evaluation: encode and decode run one fused kernel per operation
    (:mod:`graspkit.core.fused`), cache-blocked on numpy and on torch without autograd, whole
    and differentiable under torch autograd or on a GPU;
    numpy float64 batches of :data:`~graspkit.core.fused.NUMBA_MIN_ROWS` grasps or more run as
    one numba loop when numba is installed (the ``fast`` extra;
    :func:`graspkit.core.fused.kernel_backend` chooses), the validated decode with its checks
    fused into the loop (same errors, same messages);
    ``validate=False`` skips every check (the trusted path).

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

    def __init__(self, *, min_sin: float = 1e-6, approach_tol: float = 1e-6, compile: bool = False) -> None:
        if not 0.0 < float(min_sin) < 1.0:
            raise ConfigError(f"{_WHO}: min_sin must lie in (0, 1), got {min_sin!r}")
        if not float(approach_tol) >= 0.0:
            raise ConfigError(f"{_WHO}: approach_tol must be >= 0, got {approach_tol!r}")
        self.min_sin = float(min_sin)
        self.approach_tol = float(approach_tol)
        self.compile = bool(compile)
        self._compiled_kernels: dict = {}

    # ------------------------------------------------------------------ decode
    def decode(
        self, fields: Mapping[str, Array], context: CodecContext, *, validate: bool = True, out: tuple | None = None
    ) -> GraspSet:
        """Recover base-frame grasps from MonoGraspNet fields (see the class docstring).

        Args:
            fields: ``{"n_x": (N, 3), "p": (N, 2), "d": (N,), "w": (N,), "phi": (N,)}``; the
                backend and dtype of ``n_x`` are used for everything (float32 fields are decoded
                in float32).
            context: needs ``intrinsics`` and ``T_base_from_cam``; uses ``platform_normal``,
                ``gripper`` and ``angle_policy``.
            validate: ``True`` (default) checks the fields and raises the errors below. ``False``
                is the trusted path for fields the caller vouches for (exactly the declared
                fields, ``(N, ...)`` arrays of one backend and float dtype, finite, unit ``n_x``,
                ``d > 0``, widths in range, no degenerate grasp, feasible ``phi`` or the clamp
                policy): no check runs, and the result is identical to the validated path's.
            out: ``(poses (N, 4, 4), contacts (N, 2, 3))`` buffers of the fields' backend, dtype
                and device to decode into (``None``: fresh arrays); the returned set holds them.
                Reusing buffers batch after batch saves the page faults of fresh memory.

        Returns:
            ``GraspSet`` in the ``"base"`` frame with ``contacts = [P1*, P2*]`` and
            ``gripper = context.gripper``. The poses are proper rotations by construction from
            validated fields, so the set is not validated a second time.

        Raises:
            FieldError: missing/unknown field, ``n_x`` not unit (tolerance 1e-3), ``d <= 0``.
            ShapeError, NonFiniteError: bad shapes, NaN or inf (also in the decoded contacts).
            ContextError: no intrinsics or no ``T_base_from_cam`` in ``context``.
            DegenerateGraspError: ``n_x`` (base) within ``min_sin`` of parallel to ``n``.
            InfeasibleAngleError: ``angle_policy == "raise"`` and ``phi`` infeasible.
            WidthError: ``w < 0`` or ``w > gripper.max_width``.
            InputTypeError, ShapeError: an ``out`` buffer of another backend, dtype, device or shape.
        """
        f = self.check_fields(fields)[0] if validate else fields
        intrinsics = context.require_intrinsics(_WHO)
        n_x = f["n_x"]
        n = int(n_x.shape[0])
        buffers = check_outs(out, ("poses", "contacts"), ((n, 4, 4), (n, 2, 3)), n_x, f"{_WHO}.decode")
        consts = _decode_constants(context, intrinsics, eps_for(n_x))
        inputs = (*columns(n_x), *columns(f["p"]), f["d"], f["w"], f["phi"])
        if validate and context.angle_policy != "raise":
            # numba: the checks below fused into the decode loop (None: not taken, or flagged)
            g = context.gripper
            flag_consts = (1e-3, g.max_width * (1 + 1e-6), self.min_sin)  # check_unit_norms' default tol
            done = evaluate_checked(
                _decode_kernel, consts, inputs, (POSE, CONTACTS), _decode_flags, flag_consts, out=buffers
            )
            if done is not None:
                poses, contacts = done
                return GraspSet(poses=poses, widths=f["w"], frame="base", contacts=contacts, gripper=g, validate=False)
        # validated: also s = |n_x x n| and |n_x| (the kernel's own norm: no separate pass)
        outs = (POSE, CONTACTS, SCALAR, SCALAR) if validate else (POSE, CONTACTS)
        buffers += [None] * (len(outs) - 2)
        res = evaluate(_decode_kernel, consts, inputs, outs, compiled=self._compiled("decode", outs), out=buffers)
        if validate:
            self._check_decoded_fields(f, res[3], context)
            s = res[2]
            self._raise_degenerate(s)
            if context.angle_policy == "raise":
                self._raise_infeasible(f["phi"], s)
            check_finite(res[1], f"{_WHO}: decoded contacts")
        return GraspSet(
            poses=res[0], widths=f["w"], frame="base", contacts=res[1], gripper=context.gripper, validate=False
        )

    def degenerate_mask(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        """``(N,)`` bool (fields' backend and device): True where :meth:`decode` would raise
        :class:`DegenerateGraspError`, i.e. ``s = |n_x x n| < min_sin`` with ``n_x`` in the base
        frame. Validates the fields like :meth:`decode` (needs ``T_base_from_cam``)."""
        return self._plane_sine(fields, context) < self.min_sin

    def phi_range(self, fields: Mapping[str, Array], context: CodecContext) -> tuple[Array, Array]:
        """Feasible ``phi`` interval ``([acos s, pi - acos s])`` per grasp, from ``n_x`` alone.

        Returns:
            ``(phi_min (N,), phi_max (N,))`` radians; the clamp rule maps ``phi`` to the nearest
            point of this interval. Degenerate grasps give ``(~pi/2, ~pi/2)``.
        """
        s = self._plane_sine(fields, context)
        xp = namespace(s)
        lo = xp.acos(xp.clip(s, 0.0, 1.0))
        return lo, math.pi - lo

    def camera_side(self, fields: Mapping[str, Array], context: CodecContext) -> Fields:
        """The fields with each grasp's approach on the camera's side of its closing axis.

        ``phi`` and ``pi - phi`` (same ``n_x, p, d, w``) are the two *mirror* grasps about the
        closing axis: ``alpha = cos phi`` changes sign, so the approach ``n_z = alpha v - beta u``
        (class docstring) has its ``v`` component reflected. Of the pair this keeps the one whose
        approach is closer to the camera's viewing direction ``e_z`` (its optical axis): the hand
        comes from the camera's side, through space the image shows free, towards the visible
        contact ``P1``. With ``v = (n_x x n) / s`` in the camera frame (``n`` the platform normal
        there), ``n_z . e_z = alpha v_z - beta u_z`` and the mirror flips only the first term, so
        ``phi`` is kept where ``cos(phi) (n_x x n)_z >= 0`` and replaced by ``pi - phi`` elsewhere.
        Where ``(n_x x n)_z = 0`` (the closing axis in the vertical plane through the optical axis)
        or ``phi = pi / 2`` (a top-down approach) both are equally far and ``phi`` is kept.

        Returns a new dict (same backend and dtype; the other fields are the inputs). Idempotent.
        ``phi``'s feasibility is unchanged (the interval ``[acos s, pi - acos s]`` is symmetric).

        Raises:
            FieldError: missing fields or bad shapes (as :meth:`check_fields`); a non-unit ``n_x``.
            ContextError: no ``T_base_from_cam`` in ``context``.
        """
        f, _ = self.check_fields(fields)
        self.check_unit(f["n_x"], "n_x")
        n_x = se3.normalize(f["n_x"])
        T = context.T_base_from_cam_like(n_x, _WHO)
        n_cam = T[:3, :3].T @ context.platform_normal_like(n_x)  # R^T n: the platform normal, camera frame
        v_z = n_x[:, 0] * n_cam[1] - n_x[:, 1] * n_cam[0]  # (n_x x n) . e_z, camera frame
        xp = namespace(n_x)
        phi = f["phi"]
        out = dict(fields)
        out["phi"] = xp.where(xp.cos(phi) * v_z < 0.0, math.pi - phi, phi)
        return out

    def ray_side(self, fields: Mapping[str, Array], context: CodecContext) -> Fields:
        """The fields with each grasp's approach the member of its mirror pair (``phi`` /
        ``pi - phi``, :meth:`camera_side`) whose approach is closer to *perpendicular* to the viewing
        ray through ``p``.

        A depth error moves ``P1`` (and the whole grasp) along that ray, ``r = K^-1 [u, v, 1]^T``.
        In the hand's frame the move splits into the closing axis ``n_x`` (the same for both
        members; the open fingers' gap absorbs it), the fingers' breadth ``n_y`` (the pads slide
        along the object) and the approach ``n_z`` (the palm or the fingertips meet the object, or
        the pads miss it: the least tolerant). With ``u, v`` of the class docstring (camera frame),
        ``n_z . r = alpha (v . r) - beta (u . r)`` and the mirror flips only ``alpha``, so
        ``|n_z . r|`` is the smaller for ``phi`` where ``cos(phi) (v . r) (u . r) >= 0`` (kept; ties
        keep ``phi``), else for ``pi - phi``. Returns a new dict; idempotent.

        Raises:
            FieldError: missing fields or bad shapes (as :meth:`check_fields`); a non-unit ``n_x``.
            ContextError: no intrinsics or no ``T_base_from_cam`` in ``context``.
        """
        f, _ = self.check_fields(fields)
        self.check_unit(f["n_x"], "n_x")
        intr = context.require_intrinsics(_WHO)
        n_x = se3.normalize(f["n_x"])
        xp = namespace(n_x)
        T = context.T_base_from_cam_like(n_x, _WHO)
        n_cam = T[:3, :3].T @ context.platform_normal_like(n_x)
        p = f["p"]
        r = xp.stack([(p[:, 0] - intr.cx) / intr.fx, (p[:, 1] - intr.cy) / intr.fy, xp.ones_like(p[:, 0])], axis=-1)
        c = n_x @ n_cam
        u = n_cam[None, :] - c[:, None] * n_x  # (n - c n_x), unnormalised: only signs matter
        v = xp.stack([n_x[:, 1] * n_cam[2] - n_x[:, 2] * n_cam[1], n_x[:, 2] * n_cam[0] - n_x[:, 0] * n_cam[2],
                      n_x[:, 0] * n_cam[1] - n_x[:, 1] * n_cam[0]], axis=-1)  # fmt: skip  # n_x x n = s v
        score = xp.cos(f["phi"]) * xp.sum(v * r, axis=-1) * xp.sum(u * r, axis=-1)
        out = dict(fields)
        out["phi"] = xp.where(score < 0.0, math.pi - f["phi"], f["phi"])
        return out

    # ------------------------------------------------------------------ encode
    def encode(
        self, grasps: GraspSet, context: CodecContext, *, validate: bool = True, out: Mapping | None = None
    ) -> Fields:
        """MonoGraspNet fields of ``grasps`` (frame ``"camera"`` or ``"base"``).

        Args:
            grasps: the grasps; their backend and dtype are kept.
            context: needs ``intrinsics`` and ``T_base_from_cam``; uses ``platform_normal`` and
                ``gripper`` (for ``contact_depth``).
            validate: ``False`` skips the representability checks below (the caller vouches
                that every grasp is representable, e.g. after :meth:`representable_mask`); the
                fields are identical to the validated path's.
            out: buffers to encode into, ``{name: (N, *shape)}`` for exactly the five fields, in
                the grasps' backend, dtype and device (``None``: fresh arrays).

        Returns:
            ``{"n_x": (N, 3), "p": (N, 2), "d": (N,), "w": (N,), "phi": (N,)}`` (new arrays, or
            the ``out`` buffers; no views of ``grasps``).

        Raises:
            UnrepresentableGraspError: naming the indices of grasps that approach upwards or
                horizontally, have a degenerate closing axis, or whose ``P1`` is behind the camera.
            ContextError, FrameError: missing intrinsics / ``T_base_from_cam``, unknown frame.
            InputTypeError, ShapeError: ``out`` of other fields, backend, dtype, device or shape.
        """
        res = self._encode_parts(grasps, context, checks=validate, out=out)
        if validate:
            up, degenerate, behind = (to_numpy(m) for m in self._unrepresentable(res))
            problems = [
                (up, f"approach does not point towards the platform (a . n >= -{self.approach_tol:g})"),
                (degenerate, f"closing axis parallel to the platform normal (|x x n| < {self.min_sin:g})"),
                (behind, "contact P1 is not in front of the camera (d <= 0)"),
            ]
            msgs = [f"{why} at indices {format_indices(m)}" for m, why in problems if m.any()]
            if msgs:
                raise UnrepresentableGraspError(f"{_WHO}: cannot encode grasps: " + "; ".join(msgs))
        return {"n_x": res[0], "p": res[1], "d": res[2], "w": res[3], "phi": res[4]}

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool (grasps' backend and device): True where :meth:`encode` accepts the grasp
        (approach towards the platform, closing axis not degenerate, ``P1`` in front of the camera)."""
        up, degenerate, behind = self._unrepresentable(self._encode_parts(grasps, context, checks=True))
        return ~(up | degenerate | behind)

    # ------------------------------------------------------------------ helpers
    def _compiled(self, op: str, outs: tuple[Out, ...]):
        """The ``torch.compile``-d kernel for ``op`` (``None`` unless ``compile=True``)."""
        if not self.compile:
            return None
        key = (op, len(outs))
        if key not in self._compiled_kernels:
            kernel = _decode_kernel if op == "decode" else _encode_kernel
            self._compiled_kernels[key] = compiled_whole(kernel, outs)
        return self._compiled_kernels[key]

    def _check_decoded_fields(self, f: Fields, n_x_norm: Array, context: CodecContext) -> None:
        """The field checks besides :meth:`check_fields`: unit ``n_x`` (from its norms
        ``n_x_norm``, computed by the decode kernel), ``d > 0``, widths."""
        self.check_unit_norms(n_x_norm, "n_x")
        xp = namespace(f["n_x"])
        bad_d = f["d"] <= 0.0
        if bool(xp.any(bad_d)):
            raise FieldError(
                f"{_WHO}.d: depth must be > 0 (P1 in front of the camera) at indices {format_indices(to_numpy(bad_d))}"
            )
        g = context.gripper
        check_widths(f["w"], "widths", max_width=g.max_width, gripper_name=g.name)

    def _plane_sine(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        """``s = |n_x x n|`` ``(N,)`` per grasp (``n_x`` in the base frame), fields validated."""
        f, _ = self.check_fields(fields)
        self.check_unit(f["n_x"], "n_x")
        n_x = se3.normalize(f["n_x"])
        T = context.T_base_from_cam_like(n_x, _WHO)
        s, _ = _plane_basis(se3.transform_directions(T, n_x), context.platform_normal_like(n_x))
        return s

    def _raise_degenerate(self, s: Array) -> None:
        bad = to_numpy(s < self.min_sin)
        if bad.any():
            raise DegenerateGraspError(
                f"{_WHO}: closing direction n_x is parallel to the platform normal (|n_x x n| < {self.min_sin:g}), "
                f"n_y is undetermined, at indices {format_indices(bad)}; filter with degenerate_mask()"
            )

    def _raise_infeasible(self, phi: Array, s: Array) -> None:
        """``angle_policy == "raise"``: ``phi`` outside ``[0, pi]`` or ``|cos phi| > s`` (beyond the
        dtype's structural tolerance)."""
        xp = namespace(phi)
        tol = default_atol(phi)
        out = to_numpy((phi < -tol) | (phi > math.pi + tol))
        if out.any():
            raise InfeasibleAngleError(f"{_WHO}.phi: outside [0, pi] at indices {format_indices(out)}")
        infeasible = to_numpy(xp.abs(xp.cos(xp.clip(phi, 0.0, math.pi)) / s) > 1.0 + tol)
        if infeasible.any():
            raise InfeasibleAngleError(
                f"{_WHO}.phi: infeasible angle, |cos phi| > sqrt(1 - (n_x . n)^2) (no unit n_y), at indices "
                f"{format_indices(infeasible)}; feasible range is [acos s, pi - acos s] (see phi_range())"
            )

    def _encode_parts(
        self, grasps: GraspSet, context: CodecContext, *, checks: bool, out: Mapping | None = None
    ) -> list[Array]:
        """Fields ``[n_x, p, d, w, phi]`` of ``grasps`` (into ``out``'s buffers if given) and,
        with ``checks``, the per-grasp ``[a . n, |x x n|]`` used by the representability tests."""
        if not isinstance(grasps, GraspSet):
            raise FieldError(f"{_WHO}: encode expects a GraspSet, got {type(grasps).__name__}")
        intrinsics = context.require_intrinsics(_WHO)
        frame = grasps.frame
        T_cam = context.T_between("camera", frame, _WHO)
        n_f = context.platform_normal_in(frame, _WHO)
        consts = (
            *T_cam[:3, :3].reshape(-1).tolist(),
            *T_cam[:3, 3].tolist(),
            *n_f.tolist(),
            intrinsics.fx,
            intrinsics.fy,
            intrinsics.cx,
            intrinsics.cy,
            context.gripper.contact_depth,
        )
        P = grasps.poses
        inputs = (*(P[:, r, c] for c in range(4) for r in range(3)), grasps.widths)
        outs = (vector(3), vector(2), SCALAR, SCALAR, SCALAR, *((SCALAR, SCALAR) if checks else ()))
        n = int(P.shape[0])
        shapes = {spec.name: (n, *spec.shape) for spec in self.fields}
        buffers = check_out_fields(out, shapes, P, f"{_WHO}.encode")
        buffers = [buffers[list(shapes).index(k)] for k in ("n_x", "p", "d", "w", "phi")] + [None] * (len(outs) - 5)
        return evaluate(_encode_kernel, consts, inputs, outs, compiled=self._compiled("encode", outs), out=buffers)

    def _unrepresentable(self, res: list[Array]):
        """``(N,)`` bool masks in the grasps' backend: (approach not towards the platform,
        degenerate closing axis, ``P1`` not in front of the camera)."""
        d, a_dot_n, s = res[2], res[5], res[6]
        return a_dot_n >= -self.approach_tol, s < self.min_sin, d <= 0.0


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


def _decode_constants(context: CodecContext, intrinsics, eps: float) -> tuple[float, ...]:
    """``c`` of :func:`_decode_kernel`: ``R_base_from_cam`` (9, row-major), ``t`` (3), platform
    normal (3), ``fx, fy, cx, cy``, contact depth, ``eps^2``."""
    T = context.T_between("base", "camera", _WHO)
    n = context.platform_normal_in("base", _WHO)
    return (
        *T[:3, :3].reshape(-1).tolist(),
        *T[:3, 3].tolist(),
        *n.tolist(),
        intrinsics.fx,
        intrinsics.fy,
        intrinsics.cx,
        intrinsics.cy,
        context.gripper.contact_depth,
        eps * eps,
    )


def _decode_kernel(o, c, nx0, nx1, nx2, pu, pv, d, w, phi):
    """Per-grasp decoding (class docstring, steps 1-4) on component columns.

    Returns the pose entries (``x, y, z`` columns and ``t``), the contacts ``P1*, P2*``,
    ``s = |n_x x n|`` and ``|n_x|`` (the field as given); ``c`` from :func:`_decode_constants`.
    """
    nrm = o.sqrt(nx0 * nx0 + nx1 * nx1 + nx2 * nx2)
    inv = 1.0 / nrm
    a0, a1, a2 = nx0 * inv, nx1 * inv, nx2 * inv
    # closing axis n_x in the base frame
    x0 = c[0] * a0 + c[1] * a1 + c[2] * a2
    x1 = c[3] * a0 + c[4] * a1 + c[5] * a2
    x2 = c[6] * a0 + c[7] * a1 + c[8] * a2
    # u = (n - (n . n_x) n_x) / s, s = |n - (n . n_x) n_x|
    cn = x0 * c[12] + x1 * c[13] + x2 * c[14]
    q0, q1, q2 = c[12] - cn * x0, c[13] - cn * x1, c[14] - cn * x2
    s = o.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    si = 1.0 / s
    u0, u1, u2 = q0 * si, q1 * si, q2 * si
    # alpha = cos(phi) / s (clamp rule), beta = sqrt(max((1 - alpha)(1 + alpha), eps^2))
    al = o.clip(o.cos(o.clip(phi, 0.0, math.pi)) * si, -1.0, 1.0)
    be = o.sqrt(o.clip((1.0 - al) * (1.0 + al), c[20], None))
    v0, v1, v2 = x1 * u2 - x2 * u1, x2 * u0 - x0 * u2, x0 * u1 - x1 * u0
    y0, y1, y2 = al * u0 + be * v0, al * u1 + be * v1, al * u2 + be * v2
    z0, z1, z2 = al * v0 - be * u0, al * v1 - be * u1, al * v2 - be * u2
    # P1 = d K^-1 [u, v, 1] (camera) -> base; P2 = P1 + w n_x; t = (P1 + P2) / 2 - contact_depth n_z
    X = (pu - c[17]) / c[15] * d
    Y = (pv - c[18]) / c[16] * d
    p0 = c[0] * X + c[1] * Y + c[2] * d + c[9]
    p1 = c[3] * X + c[4] * Y + c[5] * d + c[10]
    p2 = c[6] * X + c[7] * Y + c[8] * d + c[11]
    r0, r1, r2 = p0 + w * x0, p1 + w * x1, p2 + w * x2
    cd = c[19]
    t0 = (p0 + r0) * 0.5 - cd * z0
    t1 = (p1 + r1) * 0.5 - cd * z1
    t2 = (p2 + r2) * 0.5 - cd * z2
    return (x0, x1, x2, y0, y1, y2, z0, z1, z2, t0, t1, t2, p0, p1, p2, r0, r1, r2, s, nrm)


def _decode_flags(o, k, x, r):
    """:func:`_decode_kernel`'s grasp may fail a check of the validated :meth:`decode` under the
    clamp policy (NaN counts as failing): ``k`` = unit tolerance, largest width, ``min_sin``;
    ``x`` the inputs (``x[5]`` = d, ``x[6]`` = w), ``r`` the results (``r[18]`` = s, ``r[19]`` =
    ``|n_x|``, ``r[12:18]`` the contacts)."""
    d, w = x[5], x[6]
    ok = abs(r[19] - 1.0) <= k[0] and d > 0.0 and w >= 0.0 and w <= k[1] and r[18] >= k[2]
    # finite: v - v is 0 for finite v, NaN for inf and NaN
    contacts = r[12] - r[12] + r[13] - r[13] + r[14] - r[14] + r[15] - r[15] + r[16] - r[16] + r[17] - r[17]
    return not (ok and contacts == 0.0)


def _encode_kernel(o, c, x0, x1, x2, y0, y1, y2, z0, z1, z2, t0, t1, t2, w):
    """Per-grasp encoding on the pose columns (frame ``f``) and widths; ``c``: ``R_cam_from_f``
    (9), ``t_cam_from_f`` (3), platform normal in ``f`` (3), ``fx, fy, cx, cy``, contact depth.

    Returns ``n_x`` (camera, 3), ``p`` (2), ``d``, ``w``, ``phi`` and, for the checks,
    ``a . n`` and ``|x x n|``."""
    xc0 = c[0] * x0 + c[1] * x1 + c[2] * x2
    xc1 = c[3] * x0 + c[4] * x1 + c[5] * x2
    xc2 = c[6] * x0 + c[7] * x1 + c[8] * x2
    zc0 = c[0] * z0 + c[1] * z1 + c[2] * z2
    zc1 = c[3] * z0 + c[4] * z1 + c[5] * z2
    zc2 = c[6] * z0 + c[7] * z1 + c[8] * z2
    # P1 = t + contact_depth z - (w / 2) x (camera frame), projected
    cd, h = c[19], w * 0.5
    P0 = c[0] * t0 + c[1] * t1 + c[2] * t2 + c[9] + cd * zc0 - h * xc0
    P1 = c[3] * t0 + c[4] * t1 + c[5] * t2 + c[10] + cd * zc1 - h * xc1
    d = c[6] * t0 + c[7] * t1 + c[8] * t2 + c[11] + cd * zc2 - h * xc2
    pu = c[15] * P0 / d + c[17]
    pv = c[16] * P1 / d + c[18]
    # phi = atan2(|y x n|, y . n) (rotation-invariant: computed in frame f)
    n0, n1, n2 = c[12], c[13], c[14]
    k0, k1, k2 = y1 * n2 - y2 * n1, y2 * n0 - y0 * n2, y0 * n1 - y1 * n0
    phi = o.atan2(o.sqrt(k0 * k0 + k1 * k1 + k2 * k2), y0 * n0 + y1 * n1 + y2 * n2)
    a_dot_n = z0 * n0 + z1 * n1 + z2 * n2
    cn = x0 * n0 + x1 * n1 + x2 * n2
    q0, q1, q2 = n0 - cn * x0, n1 - cn * x1, n2 - cn * x2
    s = o.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    return (xc0, xc1, xc2, pu, pv, d, w * 1.0, phi, a_dot_n, s)
