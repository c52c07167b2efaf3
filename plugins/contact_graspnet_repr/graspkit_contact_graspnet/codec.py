"""The Contact-GraspNet grasp representation ``{P1, n_x, n_z, w}`` and its width bins.

Source: Sundermeyer et al., "Contact-GraspNet: Efficient 6-DoF Grasp Generation in Cluttered
Scenes" (ICRA 2021); public code NVlabs/contact_graspnet, ``contact_graspnet/contact_graspnet.py``
(``build_6d_grasp``, ``get_model``, ``get_bin_vals``) and ``contact_graspnet/config.yaml``
(``DATA.labels.offset_bins``, ``TEST.bin_vals``). The equations are restated here; no code
is copied.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

import numpy as np

from graspkit.core import se3
from graspkit.core._array import Array, as_float_array, is_torch, namespace, to_numpy
from graspkit.core.checks import check_finite
from graspkit.core.errors import (
    ContextError,
    DegenerateGraspError,
    FieldError,
    ShapeError,
    WidthError,
    format_indices,
)
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import BaseRepresentation, CodecContext, Fields, FieldSpec

__all__ = [
    "CGN_PUBLIC_OFFSET_BINS",
    "ContactGraspNetRepresentation",
    "bin_to_width",
    "width_bin_centers",
    "width_bin_edges",
    "width_to_bin",
]

WIDTH_RTOL = 1e-6
"""Relative slack on ``max_width`` (the same as :class:`~graspkit.core.grasps.GraspSet`'s)."""

_PANDA_MAX_WIDTH = ParallelJawGripper.panda().max_width


class ContactGraspNetRepresentation(BaseRepresentation):
    """Contact-GraspNet's grasp representation: a contact point, two directions and a width.

    Fields (all batched ``(N, ...)``, OpenCV camera frame: x right, y down, z forward; metres):

    ========  =======  =====  ==============================================================
    name      shape    units  meaning
    ========  =======  =====  ==============================================================
    ``P1``    ``(3,)`` m      the observed contact point (a point of the camera's point cloud)
    ``n_x``   ``(3,)`` 1      baseline / closing direction ``b``, unit, from ``P1`` towards
                              the other contact ``P2`` (gripper ``+x``)
    ``n_z``   ``(3,)`` 1      approach direction ``a``, unit, towards the object (gripper ``+z``)
    ``w``     ``()``   m      opening width ``|P2 - P1|``, ``0 <= w <= gripper.max_width``
    ========  =======  =====  ==============================================================

    Pose (``build_6d_grasp`` of NVlabs/contact_graspnet, with the contact depth ``d`` taken
    from ``context.gripper.contact_depth``, 0.1034 m for the Franka Panda -- never a constant)::

        b <- b / |b|,   a <- a / |a|
        a <- normalize(a - (a . b) b)          # approach orthogonalised against the baseline
        R  = [b | a x b | a]                   # columns: x = closing, y = z x x, z = approach
        t  = P1 + (w / 2) b - d a              # hand-base origin
        P2 = P1 + w b

    This is graspkit's canonical gripper frame, so ``R, t`` is directly the pose
    ``T_camera_from_gripper`` of the returned :class:`GraspSet` and ``[P1, P2]`` are its
    contacts (contact ``0`` is ``P1``: the codec keeps the finger order, it does not
    canonicalise the 180-degree finger-swap symmetry).

    Decoding validates the fields, requires ``n_x`` and ``n_z`` to be unit within
    ``unit_tol`` (then renormalises them), and raises :class:`DegenerateGraspError` where the
    approach is (near) parallel to the baseline: ``|a - (a . b) b| = sin(angle(a, b)) <
    min_sin_angle``. Widths outside ``[0, gripper.max_width]`` raise :class:`WidthError`.
    Decoding works on numpy and torch (float32/float64) and is differentiable under torch.

    Encoding expresses the grasps in the camera frame (base-frame grasps need
    ``context.T_base_from_cam``), computes ``P1`` from the pose and width (``grasps.contacts``
    is not trusted), and reads ``n_x`` / ``n_z`` from the pose's columns 0 / 2.

    Contact-GraspNet predicts the width as one of 10 bins; see :func:`width_bin_edges`,
    :func:`width_to_bin` and :func:`bin_to_width`. The codec itself carries continuous widths.

    Args:
        min_sin_angle: smallest admissible ``sin`` of the angle between ``n_x`` and ``n_z``
            (default ``1e-3``, about 0.057 degrees) before decoding calls them parallel.
        unit_tol: allowed ``| |v| - 1 |`` for ``n_x`` and ``n_z`` (default ``1e-3``).

    Example:
        >>> import numpy as np
        >>> from graspkit import CodecContext
        >>> rep = ContactGraspNetRepresentation()
        >>> g = rep.decode({"P1": np.array([[0.0, 0.0, 0.5]]), "n_x": np.array([[1.0, 0.0, 0.0]]),
        ...                 "n_z": np.array([[0.0, 0.0, 1.0]]), "w": np.array([0.04])}, CodecContext())
        >>> np.round(g.poses[0, :3, 3], 4).tolist()
        [0.02, 0.0, 0.3966]
    """

    name: ClassVar[str] = "contact_graspnet"
    output_frame: ClassVar[str] = "camera"
    fields: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("P1", (3,), "m", "camera", "observed contact point P1"),
        FieldSpec(
            "n_x",
            (3,),
            "1",
            "camera",
            "unit baseline / closing direction b, from P1 towards P2",
            role="closing_direction",
        ),
        FieldSpec("n_z", (3,), "1", "camera", "unit approach direction a"),
        FieldSpec("w", (), "m", "none", "opening width |P2 - P1|", role="width"),
    )

    def __init__(self, *, min_sin_angle: float = 1e-3, unit_tol: float = 1e-3) -> None:
        if not 0.0 < min_sin_angle < 1.0:
            raise ContextError(f"{self.name}: min_sin_angle must lie in (0, 1), got {min_sin_angle}")
        if not unit_tol > 0.0:
            raise ContextError(f"{self.name}: unit_tol must be positive, got {unit_tol}")
        self.min_sin_angle = float(min_sin_angle)
        self.unit_tol = float(unit_tol)

    # ------------------------------------------------------------------ decode
    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        """Fields -> grasps in the camera frame (see the class docstring for the formula).

        Args:
            fields: ``P1 (N, 3)``, ``n_x (N, 3)``, ``n_z (N, 3)``, ``w (N,)``; numpy or torch.
            context: supplies ``gripper`` (contact depth, maximum width).

        Returns:
            GraspSet in frame ``"camera"`` with ``gripper=context.gripper`` and contacts
            ``[P1, P1 + w n_x]``, in the fields' backend and dtype.

        Raises:
            FieldError: missing/unknown field, or ``n_x`` / ``n_z`` not unit.
            ShapeError, NonFiniteError: bad shapes, NaN or inf.
            DegenerateGraspError: ``n_z`` (near) parallel to ``n_x``.
            WidthError: ``w`` negative or above ``context.gripper.max_width``.
        """
        f, _ = self.check_fields(fields)
        P1, w = f["P1"], f["w"]
        self.check_unit(f["n_x"], "n_x", tol=self.unit_tol)
        self.check_unit(f["n_z"], "n_z", tol=self.unit_tol)
        _check_widths(w, context.gripper, f"{self.name}.w")
        xp = namespace(P1)
        b = se3.normalize(f["n_x"])
        a = se3.normalize(f["n_z"])
        a_perp = a - se3.dot(a, b)[:, None] * b
        sin_ab = se3.vector_norm(a_perp)
        parallel = to_numpy(sin_ab < self.min_sin_angle)
        if parallel.any():
            raise DegenerateGraspError(
                f"{self.name}: approach n_z is (near) parallel to the baseline n_x (sin of their angle below "
                f"{self.min_sin_angle:g}) at indices {format_indices(parallel)}; the pose is undetermined"
            )
        a = a_perp / sin_ab[:, None]
        R = se3.rotmat_from_columns(b, se3.cross(a, b), a)
        d = context.gripper.contact_depth
        t = P1 + (w / 2.0)[:, None] * b - d * a
        contacts = xp.stack([P1, P1 + w[:, None] * b], axis=1)
        return GraspSet(
            poses=se3.pose_from_rotmat_translation(R, t),
            widths=w,
            frame="camera",
            contacts=contacts,
            gripper=context.gripper,
        )

    # ------------------------------------------------------------------ encode
    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        """Grasps (camera or base frame) -> fields in the camera frame.

        Args:
            grasps: canonical-frame grasps for ``context.gripper``; in frame ``"camera"``, or
                ``"base"`` together with ``context.T_base_from_cam``.
            context: supplies ``gripper`` and, for base-frame grasps, ``T_base_from_cam``.

        Returns:
            ``{"P1": (N, 3), "n_x": (N, 3), "n_z": (N, 3), "w": (N,)}`` in the grasps' backend and
            dtype (fresh arrays, not views of ``grasps``).

        Raises:
            ContextError: base-frame grasps without ``T_base_from_cam``, or ``grasps.gripper``
                differs from ``context.gripper``.
            FrameError: grasps in a frame other than ``"camera"`` / ``"base"``.
            WidthError: a width above ``context.gripper.max_width``.
        """
        gripper = context.gripper
        if grasps.gripper is not None and grasps.gripper != gripper:
            raise ContextError(
                f"{self.name}: grasps are for gripper {grasps.gripper.name!r} but the context's gripper is "
                f"{gripper.name!r} (different geometry); P1 depends on the contact depth"
            )
        cam = context.grasps_in(grasps, "camera", self.name)
        _check_widths(cam.widths, gripper, f"{self.name}.w (grasps.widths)")
        P1 = gripper.contact_points(cam.poses, cam.widths)[:, 0]
        return {
            "P1": P1,
            "n_x": _copy(cam.poses[:, :3, 0]),
            "n_z": _copy(cam.poses[:, :3, 2]),
            "w": _copy(cam.widths),
        }


def _copy(x: Array) -> Array:
    """A fresh array (torch: ``clone``, which keeps the autograd graph)."""
    return x.clone() if is_torch(x) else np.array(x, copy=True)


def _check_widths(w: Array, gripper: ParallelJawGripper, label: str) -> None:
    wn = to_numpy(w)
    neg = wn < 0
    if neg.any():
        raise WidthError(f"{label}: negative width at indices {format_indices(neg)}")
    over = wn > gripper.max_width * (1 + WIDTH_RTOL)
    if over.any():
        raise WidthError(
            f"{label}: above the {gripper.name!r} gripper's maximum {gripper.max_width} m at indices "
            f"{format_indices(over)} (largest {float(wn.max()):.4f} m)"
        )


# ---------------------------------------------------------------------- width bins
CGN_PUBLIC_OFFSET_BINS: tuple[float, ...] = (
    0.0,
    0.00794435329,
    0.0158887021,
    0.0238330509,
    0.0317773996,
    0.0397217484,
    0.0476660972,
    0.055610446,
    0.0635547948,
    0.0714991435,
    0.08,
)
"""The 11 bin edges (m) of the released Contact-GraspNet model, ``DATA.labels.offset_bins`` in
NVlabs/contact_graspnet ``contact_graspnet/config.yaml``: nine bins of about 0.0079444 m and a
last, wider one ``[0.0715, 0.08]`` -- close to, but not exactly, equal-width. Pass it as
``edges=`` to the width-bin helpers to reproduce the released model's bins."""


def width_bin_edges(
    n_bins: int = 10, max_width: float = _PANDA_MAX_WIDTH, *, edges: Sequence[float] | None = None
) -> np.ndarray:
    """Edges ``(n_bins + 1,)`` (m, float64) of the width bins.

    Default: ``n_bins`` equal-width bins over ``[0, max_width]`` (10 bins over the Panda's
    0.08 m, each 0.008 m). With ``edges`` given (e.g. :data:`CGN_PUBLIC_OFFSET_BINS`), those
    edges are validated and returned and ``n_bins`` / ``max_width`` are ignored.

    Args:
        n_bins: number of bins, ``>= 1``.
        max_width: upper edge, m, ``> 0`` (pass ``gripper.max_width``; default the Panda's).
        edges: explicit strictly increasing edges starting at 0.

    Raises:
        ShapeError: ``n_bins < 1`` or fewer than 2 edges.
        WidthError: ``max_width <= 0``, or edges not strictly increasing from 0.
    """
    if edges is not None:
        e = np.asarray(edges, dtype=np.float64)
        if e.ndim != 1 or e.size < 2:
            raise ShapeError(f"edges: expected at least 2 bin edges in a 1-D sequence, got shape {e.shape}")
        check_finite(e, "edges")
        if e[0] != 0.0 or not np.all(np.diff(e) > 0):
            raise WidthError(f"edges: must start at 0 and increase strictly, got {e.tolist()}")
        return e
    if int(n_bins) != n_bins or n_bins < 1:
        raise ShapeError(f"n_bins: expected a positive integer, got {n_bins!r}")
    if not max_width > 0:
        raise WidthError(f"max_width: must be positive, got {max_width}")
    return np.linspace(0.0, float(max_width), int(n_bins) + 1)


def width_bin_centers(
    n_bins: int = 10, max_width: float = _PANDA_MAX_WIDTH, *, edges: Sequence[float] | None = None
) -> np.ndarray:
    """Bin values ``(n_bins,)`` (m, float64): the centre of each bin, ``(e_k + e_{k+1}) / 2``.

    For the default equal-width bins this is ``(k + 1/2) max_width / n_bins``
    (0.004, 0.012, ..., 0.076 m for the Panda).

    Note:
        The released Contact-GraspNet (``TEST.bin_vals: max``, ``allow_zero_margin: 0`` in its
        config, ``get_bin_vals``) uses these centres except for the last bin, whose value is the
        upper edge, and then clips every value to ``gripper_width - extra_opening``
        (0.08 - 0.005 = 0.075 m). graspkit uses plain centres, so that
        ``width_to_bin(bin_to_width(k)) == k`` for every bin.
    """
    e = width_bin_edges(n_bins, max_width, edges=edges)
    return (e[1:] + e[:-1]) / 2.0


def width_to_bin(
    w: Array, n_bins: int = 10, max_width: float = _PANDA_MAX_WIDTH, *, edges: Sequence[float] | None = None
) -> Array:
    """Bin index of each width: ``k`` with ``e_k <= w < e_{k+1}``; ``w == max_width`` is in the last bin.

    The half-open rule is Contact-GraspNet's (``multi_bin_labels``); the released code leaves
    ``w == max_width`` in no bin (an all-zero label), graspkit puts it in the last one.

    Args:
        w: ``(...)`` widths, m, numpy or torch; ``0 <= w <= max_width`` (with relative slack 1e-6).
        n_bins, max_width, edges: the bins, see :func:`width_bin_edges`.

    Returns:
        ``(...)`` integer indices in ``[0, n_bins)`` (numpy int64 / torch int64), on ``w``'s device.

    Raises:
        NonFiniteError: NaN or inf widths.
        WidthError: a width outside ``[0, upper edge]``.
    """
    e = width_bin_edges(n_bins, max_width, edges=edges)
    w = as_float_array(w)
    check_finite(w, "w")
    wn = to_numpy(w)
    bad = (wn < 0) | (wn > e[-1] * (1 + WIDTH_RTOL))
    if bad.any():
        raise WidthError(
            f"w: widths outside the bins' range [0, {e[-1]}] m at indices {format_indices(bad.reshape(-1))}"
        )
    xp = namespace(w)
    # compared in float64 whatever w's dtype, so a float32 width is binned by its exact value
    w64 = xp.astype(w, xp.float64)
    idx = xp.searchsorted(as_float_array(e, like=w64), xp.reshape(w64, (-1,)), side="right") - 1
    idx = xp.clip(idx, 0, e.size - 2)
    return xp.reshape(xp.astype(idx, xp.int64), w.shape)


def bin_to_width(
    idx: Array, n_bins: int = 10, max_width: float = _PANDA_MAX_WIDTH, *, edges: Sequence[float] | None = None
) -> Array:
    """Width (m) of each bin index: the bin centre (:func:`width_bin_centers`).

    Args:
        idx: ``(...)`` integer bin indices in ``[0, n_bins)``, numpy or torch (e.g. the argmax of
            Contact-GraspNet's width logits).
        n_bins, max_width, edges: the bins, see :func:`width_bin_edges`.

    Returns:
        ``(...)`` widths: numpy float64, or torch of the default float dtype on ``idx``'s device.

    Raises:
        FieldError: non-integer indices, or indices outside ``[0, n_bins)``.
    """
    centres = width_bin_centers(n_bins, max_width, edges=edges)
    if not is_torch(idx):
        idx = np.asarray(idx)
    xp = namespace(idx)
    if not xp.isdtype(idx.dtype, "integral"):
        raise FieldError(f"idx: bin indices must be integers, got {idx.dtype}")
    i_np = to_numpy(idx)
    bad = (i_np < 0) | (i_np >= centres.size)
    if bad.any():
        raise FieldError(f"idx: bin index outside [0, {centres.size}) at indices {format_indices(bad.reshape(-1))}")
    if is_torch(idx):
        c = xp.asarray(centres.tolist(), device=idx.device)
        return xp.reshape(xp.take(c, xp.reshape(idx, (-1,)), axis=0), idx.shape)
    return centres[idx]
