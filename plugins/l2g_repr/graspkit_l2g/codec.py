"""The L2G grasp representation ``{P1, P2, phi}`` (vectorised, numpy and torch).

Source: L2G (antoalli/L2G), ``l2g_core/utils/grasp_utils.py``, ``getOrientation2``, which
follows the GPNet conventions. See :class:`L2GRepresentation` for every convention.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import Array, as_float_array, default_atol, namespace, to_numpy
from graspkit.core.checks import check_finite, check_widths
from graspkit.core.errors import (
    DegenerateGraspError,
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

__all__ = ["L2GAxes", "L2GRepresentation", "l2g_axes", "l2g_phi_to_monograsp_cos"]


@dataclass(frozen=True)
class L2GAxes:
    """The L2G reference axes of a batch of contact pairs (see :func:`l2g_axes`).

    Attributes:
        X: ``(N, 3)`` unit contact axis ``normalize(P1 - P2)``, negated where ``X . up <= 0`` (so ``X . up >= 0``).
        tY: ``(N, 3)`` unit ``normalize(up x X)`` (horizontal: ``tY . up = 0``).
        tZ: ``(N, 3)`` unit ``X x tY`` (``tZ . up = sqrt(1 - (X . up)^2) >= 0``).
        centre: ``(N, 3)`` contact midpoint ``(P1 + P2) / 2``, m.
        width: ``(N,)`` ``|P2 - P1|``, m.
        tilt: ``(N,)`` ``|up x X| = sqrt(1 - (X . up)^2)``, the sine of the angle between the
            contact axis and the platform normal.
        zero_width: ``(N,)`` bool, ``width <= tol`` (``X`` undefined).
        parallel: ``(N,)`` bool, ``tilt <= tol`` (contact axis parallel to ``up``: ``tY`` undefined);
            also True where ``zero_width``.
        tol: the dtype's structural tolerance (:func:`graspkit.core.arrays.default_atol`:
            1e-8 for float64, 1e-4 for float32), used for both degeneracy tests.
    """

    X: Array
    tY: Array
    tZ: Array
    centre: Array
    width: Array
    tilt: Array
    zero_width: Array
    parallel: Array
    tol: float

    @property
    def degenerate(self) -> Array:
        """``(N,)`` bool: ``zero_width | parallel``."""
        return self.zero_width | self.parallel


def l2g_axes(P1: Array, P2: Array, up: Array) -> L2GAxes:
    """L2G's ``getOrientation2`` reference axes for contacts ``P1``, ``P2``.

    ``centre = (P1 + P2) / 2``; ``X = normalize(P1 - centre)``, negated where ``X . up <= 0``;
    ``tY = normalize(up x X)``; ``tZ = X x tY``. Computed as ``b = normalize(P2 - P1)`` (the
    canonical closing axis; ``normalize(P1 - centre) = -b``) and ``X = b`` where ``b . up >= 0``,
    else ``-b``. Encoder and decoder both evaluate these expressions (:func:`_axes`), on the
    same contact floats, so they always take the same sign decision for ``X`` (which matters
    for horizontal contact axes, ``X . up = 0``, where L2G negates).

    Degenerate rows (zero width, contact axis parallel to ``up``) get non-finite placeholder
    axes and are flagged in the result; the callers raise on them.

    Args:
        P1: ``(N, 3)`` contact c1, m, base frame.
        P2: ``(N, 3)`` contact c2, m, base frame (same backend and dtype).
        up: ``(3,)`` unit platform normal (any backend; used as constants).
    Returns:
        :class:`L2GAxes`.
    """
    tol = default_atol(P1)
    consts = tuple(float(v) for v in to_numpy(up).reshape(-1))
    X, tY, tZ, centre, width, tilt = evaluate(
        _axes_kernel, consts, (*columns(P1), *columns(P2)), (vector(3), vector(3), vector(3), vector(3), SCALAR, SCALAR)
    )
    zero_width = width <= tol
    parallel = (tilt <= tol) | zero_width
    return L2GAxes(X, tY, tZ, centre, width, tilt, zero_width, parallel, tol)


def _axes(o, u0, u1, u2, p0, p1, p2, q0, q1, q2):
    """Component form of :func:`l2g_axes` for contacts ``p = P1``, ``q = P2`` and up ``u``.

    Returns ``(b, X, tY, tZ, width, tilt)`` with ``b = (P2 - P1) / width`` the closing axis
    (vectors as 3-tuples of columns)."""
    d0, d1, d2 = q0 - p0, q1 - p1, q2 - p2
    width = o.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    iw = 1.0 / width
    b0, b1, b2 = d0 * iw, d1 * iw, d2 * iw
    keep = b0 * u0 + b1 * u1 + b2 * u2 >= 0.0  # X = b, else -b (array branches keep the dtype)
    X0, X1, X2 = o.where(keep, b0, -b0), o.where(keep, b1, -b1), o.where(keep, b2, -b2)
    k0, k1, k2 = u1 * X2 - u2 * X1, u2 * X0 - u0 * X2, u0 * X1 - u1 * X0
    tilt = o.sqrt(k0 * k0 + k1 * k1 + k2 * k2)
    it = 1.0 / tilt
    y0, y1, y2 = k0 * it, k1 * it, k2 * it
    z0, z1, z2 = X1 * y2 - X2 * y1, X2 * y0 - X0 * y2, X0 * y1 - X1 * y0
    return (b0, b1, b2), (X0, X1, X2), (y0, y1, y2), (z0, z1, z2), width, tilt


def _axes_kernel(o, c, p0, p1, p2, q0, q1, q2):
    """:func:`l2g_axes` as a kernel (``c`` = up): ``X, tY, tZ, centre, width, tilt``."""
    _, X, tY, tZ, width, tilt = _axes(o, c[0], c[1], c[2], p0, p1, p2, q0, q1, q2)
    return (*X, *tY, *tZ, (p0 + q0) * 0.5, (p1 + q1) * 0.5, (p2 + q2) * 0.5, width, tilt)


def _decode_kernel(o, c, p0, p1, p2, q0, q1, q2, phi):
    """Decoding on component columns; ``c`` = up (3), contact depth. Returns the pose entries
    (closing ``b``, ``y = a x b``, approach ``a = -Z``, origin), the contacts, width and tilt."""
    b, _, tY, tZ, width, tilt = _axes(o, c[0], c[1], c[2], p0, p1, p2, q0, q1, q2)
    phi = o.clip(phi, 0.0, math.pi)
    cp, sp = o.cos(phi), o.sin(phi)
    a0, a1, a2 = -(cp * tY[0] + sp * tZ[0]), -(cp * tY[1] + sp * tZ[1]), -(cp * tY[2] + sp * tZ[2])
    b0, b1, b2 = b
    y0, y1, y2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    cd = c[3]
    t0, t1, t2 = (p0 + q0) * 0.5 - cd * a0, (p1 + q1) * 0.5 - cd * a1, (p2 + q2) * 0.5 - cd * a2
    return (b0, b1, b2, y0, y1, y2, a0, a1, a2, t0, t1, t2, p0, p1, p2, q0, q1, q2, width, tilt)


def _decode_flags(o, k, x, r):
    """:func:`_decode_kernel`'s grasp may fail a check of the validated :meth:`decode` (NaN counts as
    failing): ``k`` = degeneracy tolerance, largest width; ``r`` the results (``r[18]`` width,
    ``r[19]`` tilt, ``r[9:12]`` the hand-base origin)."""
    width, tilt = r[18], r[19]
    ok = width > k[0] and tilt > k[0] and width >= 0.0 and width <= k[1]
    origin = r[9] - r[9] + r[10] - r[10] + r[11] - r[11]  # 0 when finite, NaN for inf and NaN
    return not (ok and origin == 0.0)


def _encode_kernel(o, c, x0, x1, x2, z0, z1, z2, t0, t1, t2, w):
    """Encoding from the pose columns ``x, z, t`` (frame ``f``) and widths; ``c``:
    ``R_base_from_f`` (9, row-major), ``t_base_from_f`` (3), up (3), contact depth. Returns
    ``P1, P2, phi`` and, for the checks, width, tilt and ``sin(phi)``."""
    xb0 = c[0] * x0 + c[1] * x1 + c[2] * x2
    xb1 = c[3] * x0 + c[4] * x1 + c[5] * x2
    xb2 = c[6] * x0 + c[7] * x1 + c[8] * x2
    zb0 = c[0] * z0 + c[1] * z1 + c[2] * z2
    zb1 = c[3] * z0 + c[4] * z1 + c[5] * z2
    zb2 = c[6] * z0 + c[7] * z1 + c[8] * z2
    cd, h = c[15], w * 0.5
    m0 = c[0] * t0 + c[1] * t1 + c[2] * t2 + c[9] + cd * zb0
    m1 = c[3] * t0 + c[4] * t1 + c[5] * t2 + c[10] + cd * zb1
    m2 = c[6] * t0 + c[7] * t1 + c[8] * t2 + c[11] + cd * zb2
    p0, p1, p2 = m0 - h * xb0, m1 - h * xb1, m2 - h * xb2
    q0, q1, q2 = m0 + h * xb0, m1 + h * xb1, m2 + h * xb2
    _, _, tY, tZ, width, tilt = _axes(o, c[12], c[13], c[14], p0, p1, p2, q0, q1, q2)
    # Z = -approach; cos(phi) = Z . tY, sin(phi) = Z . tZ
    cp = -(zb0 * tY[0] + zb1 * tY[1] + zb2 * tY[2])
    sp = -(zb0 * tZ[0] + zb1 * tZ[1] + zb2 * tZ[2])
    phi = o.atan2(o.clip(sp, 0.0, None), cp)
    return (p0, p1, p2, q0, q1, q2, phi, width, tilt, sp)


def l2g_phi_to_monograsp_cos(phi: Array, P1: Array, P2: Array, platform_normal: Array) -> Array:
    """MonoGraspNet's ``cos(phi_mono)`` of the grasp given by L2G fields ``(P1, P2, phi)``.

    MonoGraspNet's angle is defined by ``cos(phi_mono) = n_y . n`` with ``n_y`` the canonical
    gripper ``y`` axis (``y = approach x closing``, closing ``P1 -> P2``) and ``n`` the platform
    normal. With ``Z = cos(phi) tY + sin(phi) tZ``, ``approach = -Z`` and ``closing = -s X``
    (``s = +1`` where ``(P1 - P2) . n > 0``, else ``-1``, i.e. whether L2G negated ``X``):
    ``y = s (Z x X) = s (sin(phi) tY - cos(phi) tZ)`` and, as ``tY . n = 0`` and
    ``tZ . n = sqrt(1 - X_z^2)`` (``X_z = X . n``)::

        cos(phi_mono) = -s * sqrt(1 - X_z^2) * cos(phi_L2G)

    so ``|cos(phi_mono)| = sqrt(1 - X_z^2) |cos(phi_L2G)|``: the two angles agree only for a
    horizontal contact axis. Each codec keeps its own source's convention.

    Args:
        phi: ``(N,)`` L2G angle, rad, in ``[0, pi]``.
        P1, P2: ``(N, 3)`` contacts, m, base frame.
        platform_normal: ``(3,)`` unit platform normal, base frame.
    Returns:
        ``(N,)`` ``cos(phi_mono)`` in ``[-1, 1]``.
    """
    P1 = as_float_array(P1)
    P2 = as_float_array(P2, like=P1)
    phi = as_float_array(phi, like=P1)
    up = as_float_array(platform_normal, like=P1)
    xp = namespace(P1)
    axes = l2g_axes(P1, P2, up)
    s = xp.where(se3.dot(P1 - P2, up) > 0.0, xp.ones_like(phi), -xp.ones_like(phi))
    return -s * axes.tilt * xp.cos(phi)


class L2GRepresentation(BaseRepresentation):
    """L2G's grasp representation: the two contacts and one angle, in the base frame.

    Source: L2G (antoalli/L2G, ``l2g_core/utils/grasp_utils.py``, ``getOrientation2``;
    GPNet conventions). L2G works on world point clouds with ``z`` up; here "up" is
    ``context.platform_normal`` (base frame, default ``+z``).

    Fields (batched ``(N, ...)``, numpy or torch, float32 or float64, base frame):
        ``P1 (N, 3)`` m: contact ``c1`` = the canonical contact ``P1`` (finger 1).
        ``P2 (N, 3)`` m: contact ``c2`` = the canonical contact ``P2``.
        ``phi (N,)`` rad, in ``[0, pi]``: L2G's angle.

    Pose (exactly ``getOrientation2``)::

        centre = (c1 + c2) / 2
        X  = normalize(c1 - centre);  X = -X  if X . up <= 0
        tY = normalize(up x X)                      # horizontal
        tZ = X x tY                                 # tZ . up = sqrt(1 - X_z^2) >= 0
        Z  = cos(phi) tY + sin(phi) tZ              # sin(phi) >= 0
        Y  = Z x X                                  # GPNet rotation [X, Y, Z]

    GPNet's gripper has its palm on ``+Z``, so it approaches the object along ``-Z``.
    Mapping to graspkit's canonical gripper frame (:mod:`graspkit.core.gripper`):

        approach ``a = -Z``; closing ``x = normalize(P2 - P1)`` (finger order kept, so there
        is no symmetry ambiguity: ``decode(encode(g))`` is ``g`` itself, not its finger-swapped
        twin); ``y = a x x``; origin ``t = centre - gripper.contact_depth * a``;
        width ``|P2 - P1|``; contacts ``[P1, P2]``.

    Hence ``phi = pi/2`` gives ``a = -tZ``, the most downward approach perpendicular to the
    contact axis (a top-down grasp, ``a = -up``, when the contact axis is horizontal), and
    ``phi = 0`` / ``pi`` are horizontal approaches (``a = -tY`` / ``+tY``), with
    ``a . up = -sin(phi) sqrt(1 - X_z^2) <= 0`` for every ``phi`` in ``[0, pi]``, so
    only grasps whose approach does not point away from the platform (``a . up <= 0``) are
    representable. For the relation to MonoGraspNet's angle see
    :func:`l2g_phi_to_monograsp_cos`.

    Decoding:
        * ``phi`` outside ``[0, pi]``: ``context.angle_policy == "clamp"`` clips it to
          ``[0, pi]``; ``"raise"`` raises :class:`InfeasibleAngleError` naming the indices.
        * ``|P2 - P1| <= tol`` (``X`` undefined) or ``|up x X| <= tol`` (contact axis parallel
          to ``up``, ``tY`` undefined) raise :class:`DegenerateGraspError` naming the indices;
          ``tol`` is 1e-8 (float64) / 1e-4 (float32) (:func:`graspkit.core.arrays.default_atol`).
        * widths above ``context.gripper.max_width`` raise :class:`WidthError` (from GraspSet).
        * differentiable in torch (``phi``, ``P1``, ``P2``), away from ``X . up = 0``, where
          L2G's sign flip of ``X`` makes the pose jump.

    Encoding:
        grasps (any frame :meth:`CodecContext.grasps_in` can map to ``"base"``) ->
        ``P1, P2 = contact_points(context.gripper)``; ``X, tY, tZ`` from them as above;
        ``Z = -approach``; ``phi = atan2(Z . tZ, Z . tY)``. Grasps with ``sin(phi) < -tol``
        (approach pointing away from the platform), zero width or a closing axis parallel to
        ``up`` raise :class:`UnrepresentableGraspError` naming the indices; a
        ``sin(phi)`` in ``[-tol, 0)`` is clamped to 0. :meth:`representable_mask` tells
        the representable grasps beforehand.

    Args:
        compile: evaluate torch inputs with a ``torch.compile`` (inductor) fused kernel (default
            ``False``: eager); the first call per process and operation compiles.

    Evaluation: one fused kernel per operation (:mod:`graspkit.core.fused`), cache-blocked on
    numpy and on torch without autograd, whole and differentiable under autograd or on a GPU;
    numpy float64 batches of :data:`~graspkit.core.fused.NUMBA_MIN_ROWS` grasps or more run as
    one numba loop when numba is installed (the ``fast`` extra;
    :func:`graspkit.core.fused.kernel_backend` chooses), the validated decode with its checks
    fused into the loop (same errors, same messages);
    ``validate=False`` skips every check (the trusted path).

    Example:
        >>> import numpy as np
        >>> from graspkit import CodecContext
        >>> rep = L2GRepresentation()
        >>> f = {"P1": np.array([[0.02, 0.0, 0.1]]), "P2": np.array([[-0.02, 0.0, 0.1]]),
        ...      "phi": np.array([np.pi / 2])}
        >>> g = rep.decode(f, CodecContext())
        >>> bool(np.allclose(g.approach, [[0, 0, -1]])), bool(np.allclose(g.translations, [[0, 0, 0.2034]]))
        (True, True)
    """

    name: ClassVar[str] = "l2g"
    output_frame: ClassVar[str] = "base"
    fields: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("P1", (3,), "m", "base", "contact c1 (the canonical P1, finger 1)"),
        FieldSpec("P2", (3,), "m", "base", "contact c2 (the canonical P2, finger 2)"),
        FieldSpec(
            "phi", (), "rad", "none", "L2G angle in [0, pi]: -approach = cos(phi) tY + sin(phi) tZ", role="angle"
        ),
    )

    def __init__(self, *, compile: bool = False) -> None:
        self.compile = bool(compile)
        self._compiled_kernels: dict = {}

    # ------------------------------------------------------------------ decode
    def decode(
        self, fields: Mapping[str, Array], context: CodecContext, *, validate: bool = True, out: tuple | None = None
    ) -> GraspSet:
        """L2G fields -> GraspSet in the ``"base"`` frame (see the class docstring).

        Args:
            fields: ``{"P1": (N, 3) m, "P2": (N, 3) m, "phi": (N,) rad}``, base frame (float32
                fields are decoded in float32).
            context: supplies ``platform_normal``, ``gripper`` and ``angle_policy``.
            validate: ``True`` (default) checks the fields and raises the errors below. ``False``
                is the trusted path for fields the caller vouches for (exactly the declared
                fields, ``(N, ...)`` arrays of one backend and float dtype, finite, no
                degenerate grasp, widths in range, ``phi`` in ``[0, pi]`` or the clamp policy):
                no check runs, and the result is identical to the validated path's.
            out: ``(poses (N, 4, 4), contacts (N, 2, 3))`` buffers of the fields' backend, dtype
                and device to decode into (``None``: fresh arrays); the returned set holds them.
        Returns:
            GraspSet (``frame="base"``, ``gripper=context.gripper``, ``contacts=[P1, P2]``)
            in the fields' backend and dtype; its rotations are orthonormal by construction
            (closing, ``tY`` and ``tZ`` are built from one unit axis), so it is not validated
            a second time.
        Raises:
            FieldError, ShapeError, NonFiniteError: malformed fields.
            InfeasibleAngleError: ``phi`` outside ``[0, pi]`` with ``angle_policy="raise"``.
            DegenerateGraspError: zero width or contact axis parallel to the platform normal.
            WidthError: width above the gripper's maximum.
            InputTypeError, ShapeError: an ``out`` buffer of another backend, dtype, device or shape.
        """
        if validate:
            f, _ = self.check_fields(fields)
            phi = f["phi"]
            if context.angle_policy == "raise":
                xp = namespace(phi)
                outside = (phi < 0.0) | (phi > math.pi)
                if bool(xp.any(outside)):
                    raise InfeasibleAngleError(
                        f"{self.name}.phi: outside [0, pi] at indices {format_indices(to_numpy(outside))} "
                        f"(angle_policy='raise'; use 'clamp' to clip to [0, pi])"
                    )
        else:
            f = fields
        P1 = f["P1"]
        consts = (*context.platform_normal_in("base", self.name).tolist(), context.gripper.contact_depth)
        inputs = (*columns(P1), *columns(f["P2"]), f["phi"])
        outs = (POSE, CONTACTS, SCALAR, SCALAR) if validate else (POSE, CONTACTS, SCALAR)
        n = int(P1.shape[0])
        buffers = check_outs(out, ("poses", "contacts"), ((n, 4, 4), (n, 2, 3)), P1, f"{self.name}.decode")
        if validate:  # numba: the checks below fused into the decode loop (None: not taken, or flagged)
            g = context.gripper
            flag_consts = (default_atol(P1), g.max_width * (1 + 1e-6))
            fused_outs = (POSE, CONTACTS, SCALAR)
            done = evaluate_checked(
                _decode_kernel, consts, inputs, fused_outs, _decode_flags, flag_consts, out=[*buffers, None]
            )
            if done is not None:
                poses, contacts, width = done
                return GraspSet(poses=poses, widths=width, frame="base", contacts=contacts, gripper=g, validate=False)
        buffers += [None] * (len(outs) - 2)
        compiled = self._compiled("decode", _decode_kernel, outs)
        res = evaluate(_decode_kernel, consts, inputs, outs, compiled=compiled, out=buffers)
        width = res[2]
        if validate:
            tol = default_atol(P1)
            self._raise_degenerate(width <= tol, res[3] <= tol, DegenerateGraspError, "decode", tol)
            g = context.gripper
            check_widths(width, "widths", max_width=g.max_width, gripper_name=g.name)
            check_finite(res[0][:, :3, 3], f"{self.name}: decoded hand-base origins")
        return GraspSet(
            poses=res[0], widths=width, frame="base", contacts=res[1], gripper=context.gripper, validate=False
        )

    # ------------------------------------------------------------------ encode
    def encode(
        self, grasps: GraspSet, context: CodecContext, *, validate: bool = True, out: Mapping | None = None
    ) -> Fields:
        """GraspSet -> L2G fields (see the class docstring).

        Args:
            grasps: N grasps in ``"base"`` or ``"camera"`` (the latter needs
                ``context.T_base_from_cam``).
            context: supplies ``platform_normal``, ``gripper`` and ``T_base_from_cam``.
            validate: ``False`` skips the representability checks (the caller vouches that
                every grasp is representable, e.g. after :meth:`representable_mask`); the fields
                are identical to the validated path's.
            out: buffers to encode into, ``{name: (N, *shape)}`` for exactly the three fields, in
                the grasps' backend, dtype and device (``None``: fresh arrays).
        Returns:
            ``{"P1": (N, 3), "P2": (N, 3), "phi": (N,)}`` in the grasps' backend and dtype, base
            frame (fresh arrays or the ``out`` buffers).
        Raises:
            UnrepresentableGraspError: approach pointing away from the platform, zero width or
                closing axis parallel to the platform normal (indices named).
            ContextError, FrameError: the grasps cannot be expressed in the base frame.
            InputTypeError, ShapeError: ``out`` of other fields, backend, dtype, device or shape.
        """
        res = self._encode_parts(grasps, context, checks=validate, out=out)
        if validate:
            zero, parallel, upward = self._encode_problems(res, res[0])
            self._raise_degenerate(zero, parallel, UnrepresentableGraspError, "encode", default_atol(res[0]), upward)
        return {"P1": res[0], "P2": res[1], "phi": res[2]}

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool (grasps' backend): True where :meth:`encode` succeeds, i.e. nonzero width,
        closing axis not parallel to the platform normal and approach not pointing away from
        the platform (``sin(phi) >= -tol``). Filter with ``grasps.subset(mask)``."""
        res = self._encode_parts(grasps, context, checks=True)
        zero, parallel, upward = self._encode_problems(res, res[0])
        return ~(zero | parallel | upward)

    # ------------------------------------------------------------------ helpers
    def _compiled(self, op: str, kernel, outs: tuple[Out, ...]):
        """The ``torch.compile``-d kernel for ``op`` (``None`` unless ``compile=True``)."""
        if not self.compile:
            return None
        key = (op, len(outs))
        if key not in self._compiled_kernels:
            self._compiled_kernels[key] = compiled_whole(kernel, outs)
        return self._compiled_kernels[key]

    def _encode_parts(
        self, grasps: GraspSet, context: CodecContext, *, checks: bool, out: Mapping | None = None
    ) -> list[Array]:
        """``[P1, P2, phi]`` (into ``out``'s buffers if given) and, with ``checks``,
        ``[width, tilt, sin(phi)]`` per grasp."""
        T = context.T_between("base", grasps.frame, self.name)
        up = context.platform_normal_in("base", self.name)
        consts = (*T[:3, :3].reshape(-1).tolist(), *T[:3, 3].tolist(), *up.tolist(), context.gripper.contact_depth)
        P = grasps.poses
        inputs = (*(P[:, r, c] for c in (0, 2, 3) for r in range(3)), grasps.widths)
        outs = (vector(3), vector(3), SCALAR, *((SCALAR, SCALAR, SCALAR) if checks else ()))
        n = int(P.shape[0])
        shapes = {spec.name: (n, *spec.shape) for spec in self.fields}
        given = dict(zip(shapes, check_out_fields(out, shapes, P, f"{self.name}.encode"), strict=True))
        buffers = [given["P1"], given["P2"], given["phi"]] + [None] * (len(outs) - 3)
        compiled = self._compiled("encode", _encode_kernel, outs)
        return evaluate(_encode_kernel, consts, inputs, outs, compiled=compiled, out=buffers)

    @staticmethod
    def _encode_problems(res: list[Array], like: Array) -> tuple[Array, Array, Array]:
        """``(N,)`` bool masks (zero width, contact axis parallel to up, approach away from the
        platform) from :meth:`_encode_parts`'s check outputs."""
        tol = default_atol(like)
        width, tilt, sin_phi = res[3], res[4], res[5]
        zero = width <= tol
        parallel = (tilt <= tol) & ~zero
        upward = (sin_phi < -tol) & ~(zero | parallel)
        return zero, parallel, upward

    def _raise_degenerate(
        self, zero: Array, parallel: Array, error: type[Exception], op: str, tol: float, upward: Array | None = None
    ) -> None:
        zero = to_numpy(zero)
        parallel = to_numpy(parallel) & ~zero
        upward = to_numpy(upward) if upward is not None else np.zeros_like(zero)
        if not (zero.any() or parallel.any() or upward.any()):
            return
        parts = []
        if zero.any():
            parts.append(f"zero width |P2 - P1| <= {tol:g} m at indices {format_indices(zero)}")
        if parallel.any():
            parts.append(
                f"contact axis parallel to the platform normal (|up x X| <= {tol:g}) at indices "
                f"{format_indices(parallel)}"
            )
        if upward.any():
            parts.append(
                "approach pointing away from the platform (sin(phi) < 0, phi would leave [0, pi]) at indices "
                f"{format_indices(upward)}"
            )
        hint = "; filter with L2GRepresentation.representable_mask" if op == "encode" else ""
        what = "grasps cannot be written as" if op == "encode" else "fields do not determine a pose in"
        raise error(f"{self.name}.{op}: {what} L2G {{P1, P2, phi}}: " + "; ".join(parts) + hint)
