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
from graspkit.core._array import Array, as_float_array, default_atol, namespace, to_numpy
from graspkit.core.errors import (
    DegenerateGraspError,
    InfeasibleAngleError,
    UnrepresentableGraspError,
    format_indices,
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
        tol: the dtype's structural tolerance (:func:`graspkit.core._array.default_atol`:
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
    ``tY = normalize(up x X)``; ``tZ = X x tY``. Encoder and decoder both call this, on the
    same contact floats, so they always take the same sign decision for ``X`` (which matters
    for horizontal contact axes, ``X . up = 0``, where L2G negates).

    Degenerate rows (zero width, contact axis parallel to ``up``) get finite placeholder axes
    (a guarded division) and are flagged in the result; the callers raise on them.

    Args:
        P1: ``(N, 3)`` contact c1, m, base frame.
        P2: ``(N, 3)`` contact c2, m, base frame (same backend and dtype).
        up: ``(3,)`` unit platform normal in the same backend and dtype.
    Returns:
        :class:`L2GAxes`.
    """
    xp = namespace(P1, P2)
    tol = default_atol(P1)
    centre = (P1 + P2) / 2.0
    half = P1 - centre
    half_len = se3.vector_norm(half)
    width = se3.vector_norm(P2 - P1)
    zero_width = width <= tol
    X = half / xp.where(zero_width, xp.ones_like(half_len), half_len)[:, None]
    X = xp.where((se3.dot(X, up) <= 0.0)[:, None], -X, X)
    up_x = se3.cross(up, X)
    tilt = se3.vector_norm(up_x)
    parallel = (tilt <= tol) | zero_width
    tY = up_x / xp.where(parallel, xp.ones_like(tilt), tilt)[:, None]
    tZ = se3.cross(X, tY)
    return L2GAxes(X, tY, tZ, centre, width, tilt, zero_width, parallel, tol)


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
          ``tol`` is 1e-8 (float64) / 1e-4 (float32) (:func:`graspkit.core._array.default_atol`).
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

    # ------------------------------------------------------------------ decode
    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        """L2G fields -> GraspSet in the ``"base"`` frame (see the class docstring).

        Args:
            fields: ``{"P1": (N, 3) m, "P2": (N, 3) m, "phi": (N,) rad}``, base frame.
            context: supplies ``platform_normal``, ``gripper`` and ``angle_policy``.
        Returns:
            GraspSet (``frame="base"``, ``gripper=context.gripper``, ``contacts=[P1, P2]``)
            in the fields' backend and dtype.
        Raises:
            FieldError, ShapeError, NonFiniteError: malformed fields.
            InfeasibleAngleError: ``phi`` outside ``[0, pi]`` with ``angle_policy="raise"``.
            DegenerateGraspError: zero width or contact axis parallel to the platform normal.
            WidthError: width above the gripper's maximum.
        """
        f, _ = self.check_fields(fields)
        P1, P2, phi = f["P1"], f["P2"], f["phi"]
        xp = namespace(P1)
        pi = as_float_array(math.pi, like=phi)
        outside = (phi < 0.0) | (phi > pi)
        if bool(xp.any(outside)):
            if context.angle_policy == "raise":
                raise InfeasibleAngleError(
                    f"{self.name}.phi: outside [0, pi] at indices {format_indices(to_numpy(outside))} "
                    f"(angle_policy='raise'; use 'clamp' to clip to [0, pi])"
                )
            phi = xp.clip(phi, 0.0, pi)
        up = context.platform_normal_like(P1)
        axes = l2g_axes(P1, P2, up)
        self._raise_degenerate(axes, DegenerateGraspError, "decode")
        Z = xp.cos(phi)[:, None] * axes.tY + xp.sin(phi)[:, None] * axes.tZ
        approach = -Z
        closing = (P2 - P1) / axes.width[:, None]
        R = se3.rotmat_from_columns(closing, se3.cross(approach, closing), approach)
        t = axes.centre - context.gripper.contact_depth * approach
        return GraspSet(
            poses=se3.pose_from_rotmat_translation(R, t),
            widths=axes.width,
            frame="base",
            contacts=xp.stack([P1, P2], axis=1),
            gripper=context.gripper,
        )

    # ------------------------------------------------------------------ encode
    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        """GraspSet -> L2G fields (see the class docstring).

        Args:
            grasps: N grasps in ``"base"`` or ``"camera"`` (the latter needs
                ``context.T_base_from_cam``).
            context: supplies ``platform_normal``, ``gripper`` and ``T_base_from_cam``.
        Returns:
            ``{"P1": (N, 3), "P2": (N, 3), "phi": (N,)}`` in the grasps' backend and dtype, base frame.
        Raises:
            UnrepresentableGraspError: approach pointing away from the platform, zero width or
                closing axis parallel to the platform normal (indices named).
            ContextError, FrameError: the grasps cannot be expressed in the base frame.
        """
        P1, P2, phi, bad_sin, axes = self._encode_parts(grasps, context)
        self._raise_degenerate(axes, UnrepresentableGraspError, "encode", bad_sin=bad_sin)
        return {"P1": P1, "P2": P2, "phi": phi}

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool (grasps' backend): True where :meth:`encode` succeeds, i.e. nonzero width,
        closing axis not parallel to the platform normal and approach not pointing away from
        the platform (``sin(phi) >= -tol``). Filter with ``grasps.subset(mask)``."""
        _, _, _, bad_sin, axes = self._encode_parts(grasps, context)
        return ~(axes.degenerate | bad_sin)

    def _encode_parts(self, grasps: GraspSet, context: CodecContext):
        base = context.grasps_in(grasps, "base", self.name)
        xp = namespace(base.poses)
        contacts = base.contact_points(context.gripper)
        P1, P2 = contacts[:, 0, :], contacts[:, 1, :]
        up = context.platform_normal_like(base.poses)
        axes = l2g_axes(P1, P2, up)
        Z = -base.approach
        cos_phi = se3.dot(Z, axes.tY)
        sin_phi = se3.dot(Z, axes.tZ)
        bad_sin = (sin_phi < -axes.tol) & ~axes.degenerate
        phi = xp.atan2(xp.clip(sin_phi, 0.0, None), cos_phi)
        return P1, P2, phi, bad_sin, axes

    def _raise_degenerate(self, axes: L2GAxes, error: type[Exception], op: str, bad_sin: Array | None = None) -> None:
        zero = to_numpy(axes.zero_width)
        parallel = to_numpy(axes.parallel) & ~zero
        upward = to_numpy(bad_sin) if bad_sin is not None else np.zeros_like(zero)
        if not (zero.any() or parallel.any() or upward.any()):
            return
        parts = []
        if zero.any():
            parts.append(f"zero width |P2 - P1| <= {axes.tol:g} m at indices {format_indices(zero)}")
        if parallel.any():
            parts.append(
                f"contact axis parallel to the platform normal (|up x X| <= {axes.tol:g}) at indices "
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
