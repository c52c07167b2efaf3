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

from graspkit.core.arrays import Array, as_float_array, is_torch, namespace, to_numpy
from graspkit.core.checks import check_finite, check_widths
from graspkit.core.errors import (
    ContextError,
    DegenerateGraspError,
    FieldError,
    ShapeError,
    WidthError,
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

    def __init__(self, *, min_sin_angle: float = 1e-3, unit_tol: float = 1e-3, compile: bool = False) -> None:
        if not 0.0 < min_sin_angle < 1.0:
            raise ContextError(f"{self.name}: min_sin_angle must lie in (0, 1), got {min_sin_angle}")
        if not unit_tol > 0.0:
            raise ContextError(f"{self.name}: unit_tol must be positive, got {unit_tol}")
        self.min_sin_angle = float(min_sin_angle)
        self.unit_tol = float(unit_tol)
        self.compile = bool(compile)
        self._compiled_kernels: dict = {}

    # ------------------------------------------------------------------ decode
    def decode(
        self, fields: Mapping[str, Array], context: CodecContext, *, validate: bool = True, out: tuple | None = None
    ) -> GraspSet:
        """Fields -> grasps in the camera frame (see the class docstring for the formula).

        Args:
            fields: ``P1 (N, 3)``, ``n_x (N, 3)``, ``n_z (N, 3)``, ``w (N,)``; numpy or torch
                (float32 fields are decoded in float32).
            context: supplies ``gripper`` (contact depth, maximum width).
            validate: ``True`` (default) checks the fields and raises the errors below. ``False``
                is the trusted path for fields the caller vouches for (exactly the declared
                fields, ``(N, ...)`` arrays of one backend and float dtype, finite, unit
                directions not parallel, widths in range): no check runs, and the result is
                identical to the validated path's.
            out: ``(poses (N, 4, 4), contacts (N, 2, 3))`` buffers of the fields' backend, dtype
                and device to decode into (``None``: fresh arrays); the returned set holds them.

        Returns:
            GraspSet in frame ``"camera"`` with ``gripper=context.gripper`` and contacts
            ``[P1, P1 + w n_x]``, in the fields' backend and dtype. The poses are proper
            rotations by construction, so the set is not validated a second time.

        Raises:
            FieldError: missing/unknown field, or ``n_x`` / ``n_z`` not unit.
            ShapeError, NonFiniteError: bad shapes, NaN or inf (also in the decoded contacts).
            DegenerateGraspError: ``n_z`` (near) parallel to ``n_x``.
            WidthError: ``w`` negative or above ``context.gripper.max_width``.
            InputTypeError, ShapeError: an ``out`` buffer of another backend, dtype, device or shape.
        """
        f = self.check_fields(fields)[0] if validate else fields
        P1, w = f["P1"], f["w"]
        n = int(P1.shape[0])
        buffers = check_outs(out, ("poses", "contacts"), ((n, 4, 4), (n, 2, 3)), P1, f"{self.name}.decode")
        inputs = (*columns(P1), *columns(f["n_x"]), *columns(f["n_z"]), w)
        if validate:  # numba: the checks below fused into the decode loop (None: not taken, or flagged)
            g = context.gripper
            flag_consts = (self.unit_tol, g.max_width * (1 + 1e-6), self.min_sin_angle)
            done = evaluate_checked(
                _decode_kernel, (g.contact_depth,), inputs, (POSE, CONTACTS), _decode_flags, flag_consts, out=buffers
            )
            if done is not None:
                return GraspSet(poses=done[0], widths=w, frame="camera", contacts=done[1], gripper=g, validate=False)
        # validated: also sin(angle(n_x, n_z)), |n_x| and |n_z| (the kernel's own norms)
        outs = (POSE, CONTACTS, SCALAR, SCALAR, SCALAR) if validate else (POSE, CONTACTS)
        buffers += [None] * (len(outs) - 2)
        compiled = self._compiled("decode", _decode_kernel, outs)
        res = evaluate(_decode_kernel, (context.gripper.contact_depth,), inputs, outs, compiled=compiled, out=buffers)
        if validate:
            self.check_unit_norms(res[3], "n_x", tol=self.unit_tol)
            self.check_unit_norms(res[4], "n_z", tol=self.unit_tol)
            _check_widths(w, context.gripper, f"{self.name}.w")
            parallel = to_numpy(res[2] < self.min_sin_angle)
            if parallel.any():
                raise DegenerateGraspError(
                    f"{self.name}: approach n_z is (near) parallel to the baseline n_x (sin of their angle below "
                    f"{self.min_sin_angle:g}) at indices {format_indices(parallel)}; the pose is undetermined"
                )
            check_finite(res[1], f"{self.name}: decoded contacts")
        return GraspSet(
            poses=res[0], widths=w, frame="camera", contacts=res[1], gripper=context.gripper, validate=False
        )

    # ------------------------------------------------------------------ encode
    def encode(
        self, grasps: GraspSet, context: CodecContext, *, validate: bool = True, out: Mapping | None = None
    ) -> Fields:
        """Grasps (camera or base frame) -> fields in the camera frame.

        Args:
            grasps: canonical-frame grasps for ``context.gripper``; in frame ``"camera"``, or
                ``"base"`` together with ``context.T_base_from_cam``.
            context: supplies ``gripper`` and, for base-frame grasps, ``T_base_from_cam``.
            validate: ``False`` skips the gripper and width checks (trusted path); the fields
                are identical to the validated path's.
            out: buffers to encode into, ``{name: (N, *shape)}`` for exactly the four fields, in
                the grasps' backend, dtype and device (``None``: fresh arrays).

        Returns:
            ``{"P1": (N, 3), "n_x": (N, 3), "n_z": (N, 3), "w": (N,)}`` in the grasps' backend and
            dtype (fresh arrays or the ``out`` buffers, not views of ``grasps``).

        Raises:
            ContextError: base-frame grasps without ``T_base_from_cam``, or ``grasps.gripper``
                differs from ``context.gripper``.
            FrameError: grasps in a frame other than ``"camera"`` / ``"base"``.
            WidthError: a width above ``context.gripper.max_width``.
            InputTypeError, ShapeError: ``out`` of other fields, backend, dtype, device or shape.
        """
        gripper = context.gripper
        if validate:
            if grasps.gripper is not None and grasps.gripper != gripper:
                raise ContextError(
                    f"{self.name}: grasps are for gripper {grasps.gripper.name!r} but the context's gripper is "
                    f"{gripper.name!r} (different geometry); P1 depends on the contact depth"
                )
            _check_widths(grasps.widths, gripper, f"{self.name}.w (grasps.widths)")
        T = context.T_between("camera", grasps.frame, self.name)
        consts = (*T[:3, :3].reshape(-1).tolist(), *T[:3, 3].tolist(), gripper.contact_depth)
        P = grasps.poses
        inputs = (*(P[:, r, c] for c in (0, 2, 3) for r in range(3)), grasps.widths)
        outs = (vector(3), vector(3), vector(3), SCALAR)
        n = int(P.shape[0])
        names = ("P1", "n_x", "n_z", "w")
        shapes = {spec.name: (n, *spec.shape) for spec in self.fields}
        given = dict(zip(shapes, check_out_fields(out, shapes, P, f"{self.name}.encode"), strict=True))
        compiled = self._compiled("encode", _encode_kernel, outs)
        res = evaluate(_encode_kernel, consts, inputs, outs, compiled=compiled, out=[given[k] for k in names])
        return {"P1": res[0], "n_x": res[1], "n_z": res[2], "w": res[3]}

    def _compiled(self, op: str, kernel, outs: tuple[Out, ...]):
        """The ``torch.compile``-d kernel for ``op`` (``None`` unless ``compile=True``)."""
        if not self.compile:
            return None
        key = (op, len(outs))
        if key not in self._compiled_kernels:
            self._compiled_kernels[key] = compiled_whole(kernel, outs)
        return self._compiled_kernels[key]


def _decode_kernel(o, c, p0, p1, p2, b0, b1, b2, a0, a1, a2, w):
    """``build_6d_grasp`` on component columns; ``c = (contact_depth,)``. Returns the pose
    entries, the contacts ``P1, P2``, ``sin(angle(n_x, n_z))`` and the norms of the fields
    ``n_x``, ``n_z`` as given."""
    nb = o.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    ib = 1.0 / nb
    b0, b1, b2 = b0 * ib, b1 * ib, b2 * ib
    na = o.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    ia = 1.0 / na
    a0, a1, a2 = a0 * ia, a1 * ia, a2 * ia
    ab = a0 * b0 + a1 * b1 + a2 * b2
    a0, a1, a2 = a0 - ab * b0, a1 - ab * b1, a2 - ab * b2
    sin_ab = o.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    isin = 1.0 / sin_ab
    a0, a1, a2 = a0 * isin, a1 * isin, a2 * isin
    y0, y1, y2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    d, h = c[0], w * 0.5
    t0, t1, t2 = p0 + h * b0 - d * a0, p1 + h * b1 - d * a1, p2 + h * b2 - d * a2
    q0, q1, q2 = p0 + w * b0, p1 + w * b1, p2 + w * b2
    return (b0, b1, b2, y0, y1, y2, a0, a1, a2, t0, t1, t2, p0, p1, p2, q0, q1, q2, sin_ab, nb, na)


def _decode_flags(o, k, x, r):
    """:func:`_decode_kernel`'s grasp may fail a check of the validated :meth:`decode` (NaN counts as
    failing): ``k`` = unit tolerance, largest width, ``min_sin_angle``; ``x`` the inputs, ``r``
    the results (``r[18]`` sin of the angle, ``r[19]``, ``r[20]`` the norms, ``r[12:18]`` contacts)."""
    w = x[9]
    ok = abs(r[19] - 1.0) <= k[0] and abs(r[20] - 1.0) <= k[0] and w >= 0.0 and w <= k[1] and r[18] >= k[2]
    # finite: v - v is 0 for finite v, NaN for inf and NaN
    contacts = r[12] - r[12] + r[13] - r[13] + r[14] - r[14] + r[15] - r[15] + r[16] - r[16] + r[17] - r[17]
    return not (ok and contacts == 0.0)


def _encode_kernel(o, c, x0, x1, x2, z0, z1, z2, t0, t1, t2, w):
    """Fields from the pose columns ``x, z, t`` (frame ``f``) and widths; ``c``: ``R_cam_from_f``
    (9, row-major), ``t_cam_from_f`` (3), contact depth. Returns ``P1, n_x, n_z, w``."""
    xc0 = c[0] * x0 + c[1] * x1 + c[2] * x2
    xc1 = c[3] * x0 + c[4] * x1 + c[5] * x2
    xc2 = c[6] * x0 + c[7] * x1 + c[8] * x2
    zc0 = c[0] * z0 + c[1] * z1 + c[2] * z2
    zc1 = c[3] * z0 + c[4] * z1 + c[5] * z2
    zc2 = c[6] * z0 + c[7] * z1 + c[8] * z2
    d, h = c[12], w * 0.5
    P0 = c[0] * t0 + c[1] * t1 + c[2] * t2 + c[9] + d * zc0 - h * xc0
    P1 = c[3] * t0 + c[4] * t1 + c[5] * t2 + c[10] + d * zc1 - h * xc1
    P2 = c[6] * t0 + c[7] * t1 + c[8] * t2 + c[11] + d * zc2 - h * xc2
    return (P0, P1, P2, xc0, xc1, xc2, zc0, zc1, zc2, w * 1.0)


def _check_widths(w: Array, gripper: ParallelJawGripper, label: str) -> None:
    check_widths(w, label, max_width=gripper.max_width, gripper_name=gripper.name)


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
