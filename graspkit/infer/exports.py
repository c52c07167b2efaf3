"""Grasp-set exporters (and the readers that invert them): graspkit npz / JSON, GraspNet-1Billion's
17-column array, ACRONYM-style transforms.

Every writer goes through :mod:`graspkit.io` (temporary file, fsync, rename), so a reader never
sees a half-written file. Every reader validates what it reads and raises
:class:`ExportFormatError` (or the core's typed errors: :class:`~graspkit.core.errors.ShapeError`,
:class:`~graspkit.core.errors.NotARotationError`, :class:`~graspkit.core.errors.WidthError`, ...)
naming the file and the key.

Conventions shared by all formats (graspkit's, see :mod:`graspkit.core.gripper`):
    * poses are ``T_<frame>_from_gripper`` 4x4 matrices, metres; the canonical gripper frame has its
      origin at the hand base, ``+z`` = approach (towards the object), ``+x`` = closing (from contact
      ``P1`` to ``P2``), ``y = z x x``; the contacts lie at ``z = contact_depth``, ``x = -+w/2``;
    * widths are contact-to-contact openings in metres; scores are the detector's confidences;
    * the frame is named in every file (``"base"``: robot base, z up; ``"camera"``: OpenCV).

graspkit npz (:func:`save_grasps_npz`): ``poses (N,4,4)``, ``widths (N,)``, optional ``scores (N,)``
and ``contacts (N,2,3)`` (``[P1, P2]``), and 0-d strings ``frame``, ``gripper`` (the
:class:`~graspkit.core.gripper.ParallelJawGripper` as JSON), ``gripper_name``, ``format``
(``"graspkit-grasps"``) and 0-d int ``format_version`` (1). Read with ``allow_pickle=False``.

graspkit JSON (:func:`save_grasps_json`): ``{"format", "format_version", "frame", "units",
"convention", "gripper", "grasps": [{"pose": 4x4 rows, "width", "score", "contacts"?}]}``.

GraspNet-1Billion (graspnetAPI ``GraspGroup`` arrays, :func:`to_graspnet_array`): ``(N, 17)``
``[score, width, height, depth, R (9, row-major), t (3), object_id]``. graspnetAPI's gripper
frame has ``x`` = approach, ``y`` = closing (finger to finger), ``z = x x y``; its gripper model
(``plot_gripper_pro_max`` / the evaluation's collision check) has the inner finger faces at
``y = -+width/2`` and the **fingertips at** ``x = depth``, the finger region extending backwards
from there. The mapping used here:

    * rotation ``R_gn = R @ P`` with ``P = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]``, i.e. the columns of
      ``R_gn`` are ``[approach, closing, y_canonical]`` (``z_gn = approach x closing = y`` of the
      canonical frame, so ``det P = +1``); inversely ``R = R_gn @ P^T``;
    * translation = the centre of the contact baseline ``t + contact_depth * approach`` (the
      midpoint of ``P1`` and ``P2``);
    * depth = ``fingertip_depth - contact_depth`` (0.0088 m for the Panda): graspnetAPI's
      fingertips (``translation + depth * approach``) then coincide with the gripper's;
    * width = the contact-to-contact width (graspnetAPI's finger gap); height = a constant
      (graspnetAPI's default 0.02 m: the finger extent along ``z_gn``, only used by its
      collision check); object_id = ``-1`` unless given (graspnetAPI's value for predictions);
    * frame = the GraspSet's frame. GraspNet's evaluation expects the **camera** frame: pass
      ``T_target_from_frame`` (e.g. ``T_cam_from_base``) to convert first.

  The reader (:func:`from_graspnet_array`) inverts this. With ``anchor="fingertips"`` (default)
  it keeps graspnetAPI's fingertip point: ``t = translation + (depth - fingertip_depth) *
  approach``, which is exact for arrays written here and places the gripper's fingertips as deep
  as graspnetAPI's for arrays from elsewhere (their depths are 0.01..0.04 m); with
  ``anchor="center"`` the translation is taken as the contact-baseline centre whatever the depth.

ACRONYM (NVlabs/acronym HDF5 keys; :func:`save_acronym`): ``grasps/transforms (N,4,4)`` in the
canonical Panda frame, which **is** graspkit's canonical frame (identity mapping), in the object
frame for ACRONYM proper and in the GraspSet's frame here (named in ``graspkit/frame``);
``grasps/qualities/flex/object_in_gripper (N,)`` int8 when a success flag is given (ACRONYM's
label); graspkit additions: ``grasps/qualities/graspkit/score (N,)`` (scores), ``grasps/widths
(N,)`` (ACRONYM stores none), ``graspkit/frame``, ``graspkit/gripper`` (JSON); object info
``object/file`` (str) and ``object/scale`` (float). A ``.h5``/``.hdf5`` path is written with
h5py (needed only then); any other path is an npz archive with exactly the same key names
(``np.load(path)["grasps/transforms"]``), which is what graspkit writes by default: h5py is not
a graspkit dependency.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import to_numpy
from graspkit.core.checks import check_finite, check_rotation, check_shape
from graspkit.core.errors import FieldError, GraspkitError, ShapeError, format_indices
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.io import atomic_save_npz, atomic_write_bytes, atomic_write_json

__all__ = [
    "ACRONYM_KEYS",
    "GRASPNET_COLUMNS",
    "GRASPNET_DEFAULT_HEIGHT",
    "GRASPNET_FROM_CANONICAL",
    "GRASPS_FORMAT",
    "ExportFormatError",
    "GraspNetRecords",
    "from_acronym_arrays",
    "from_graspnet_array",
    "grasps_from_json_dict",
    "grasps_to_json_dict",
    "load_acronym",
    "load_graspnet",
    "load_grasps_json",
    "load_grasps_npz",
    "save_acronym",
    "save_graspnet",
    "save_grasps_json",
    "save_grasps_npz",
    "to_acronym_arrays",
    "to_graspnet_array",
]

GRASPS_FORMAT = "graspkit-grasps"
GRASPS_FORMAT_VERSION = 1

GRASPNET_COLUMNS: tuple[str, ...] = (
    "score",
    "width",
    "height",
    "depth",
    *(f"rotation_{i}{j}" for i in range(3) for j in range(3)),
    "translation_x",
    "translation_y",
    "translation_z",
    "object_id",
)
"""Names of the 17 columns of a GraspNet-1Billion grasp array (rotation row-major)."""

GRASPNET_DEFAULT_HEIGHT = 0.02
"""graspnetAPI's default gripper height (m), written into column 2."""

GRASPNET_FROM_CANONICAL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""``P`` with ``R_graspnet = R_canonical @ P``: graspnet axes (approach, closing, z) = canonical (z, x, y)."""

ACRONYM_KEYS = {
    "transforms": "grasps/transforms",
    "success": "grasps/qualities/flex/object_in_gripper",
    "score": "grasps/qualities/graspkit/score",
    "widths": "grasps/widths",
    "object_file": "object/file",
    "object_scale": "object/scale",
    "frame": "graspkit/frame",
    "gripper": "graspkit/gripper",
}
"""Key names of the ACRONYM-style file (ACRONYM's own where it has one)."""

_UNITS = {"pose_translation": "m", "width": "m", "contacts": "m", "score": "1"}
_CONVENTION = (
    "pose = T_<frame>_from_gripper (4x4, rows); canonical gripper frame: origin at the hand base, +z approach "
    "(towards the object), +x closing (contact P1 -> P2), y = z x x; contacts at z = gripper.contact_depth, "
    "x = -+width/2; width = contact-to-contact opening"
)


class ExportFormatError(GraspkitError, ValueError):
    """A grasp file is not in the expected format: a missing or extra key, a wrong type, an
    unknown format name or version."""


class GraspNetRecords(NamedTuple):
    """What :func:`from_graspnet_array` reads.

    Attributes:
        grasps: the grasps in the given frame, canonical gripper frame, scored (column 0).
        object_ids: ``(N,)`` int64 (column 16; ``-1`` = unknown).
        heights: ``(N,)`` m (column 2; not part of a GraspSet).
        depths: ``(N,)`` m (column 3).
    """

    grasps: GraspSet
    object_ids: np.ndarray
    heights: np.ndarray
    depths: np.ndarray


# ============================================================================================ helpers
def _numpy_set(grasps: GraspSet, who: str) -> GraspSet:
    if not isinstance(grasps, GraspSet):
        raise FieldError(f"{who}: expected a GraspSet, got {type(grasps).__name__}")
    return grasps.numpy()


def _gripper_of(grasps: GraspSet, gripper: ParallelJawGripper | None) -> ParallelJawGripper:
    if gripper is not None:
        return gripper
    return grasps.gripper if grasps.gripper is not None else ParallelJawGripper.panda()


def _in_frame(grasps: GraspSet, T_target_from_frame: Any, target_frame: str | None, who: str) -> GraspSet:
    if T_target_from_frame is None:
        if target_frame is not None and target_frame != grasps.frame:
            raise FieldError(
                f"{who}: target_frame {target_frame!r} differs from the grasps' frame {grasps.frame!r}; "
                "pass T_target_from_frame too"
            )
        return grasps
    if target_frame is None:
        raise FieldError(f"{who}: T_target_from_frame given without target_frame (name the frame it maps into)")
    return grasps.transformed(np.asarray(to_numpy(T_target_from_frame), dtype=grasps.poses.dtype), target_frame)


def _gripper_json(gripper: ParallelJawGripper) -> str:
    return gripper.model_dump_json()


def _gripper_from_json(text: str, where: str) -> ParallelJawGripper:
    try:
        return ParallelJawGripper.model_validate_json(text)
    except ValueError as e:
        raise ExportFormatError(f"{where}: invalid gripper description ({e})") from e


def _load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as e:
        raise ExportFormatError(f"{path}: not a readable npz archive ({type(e).__name__}: {e})") from e


def _scalar_str(arrays: Mapping[str, np.ndarray], key: str, where: str) -> str:
    if key not in arrays:
        raise ExportFormatError(f"{where}: missing key {key!r} (have {sorted(arrays)})")
    a = np.asarray(arrays[key])
    if a.shape != () or a.dtype.kind not in "US":
        raise ExportFormatError(f"{where}: {key!r} must be a 0-d string, got dtype {a.dtype} shape {a.shape}")
    v = a.item()
    return v.decode() if isinstance(v, bytes) else str(v)


# ============================================================================================ npz
def save_grasps_npz(path: str | os.PathLike, grasps: GraspSet, *, gripper: ParallelJawGripper | None = None) -> Path:
    """Write ``grasps`` as a graspkit npz (module docstring), atomically.

    Args:
        path: file path (``.npz`` is not appended).
        grasps: the grasps (numpy or torch; stored as numpy in their dtype).
        gripper: the gripper to record (default: the set's, else the Panda).

    Returns:
        ``path``.
    """
    g = _numpy_set(grasps, "save_grasps_npz")
    grip = _gripper_of(g, gripper)
    arrays: dict[str, Any] = {
        "format": np.array(GRASPS_FORMAT),
        "format_version": np.array(GRASPS_FORMAT_VERSION),
        "frame": np.array(g.frame),
        "gripper": np.array(_gripper_json(grip)),
        "gripper_name": np.array(grip.name),
        "poses": g.poses,
        "widths": g.widths,
    }
    if g.scores is not None:
        arrays["scores"] = g.scores
    if g.contacts is not None:
        arrays["contacts"] = g.contacts
    return atomic_save_npz(path, **arrays)


def load_grasps_npz(path: str | os.PathLike) -> GraspSet:
    """Read a file written by :func:`save_grasps_npz` (validated as a :class:`GraspSet`).

    Raises:
        FileNotFoundError: no such file.
        ExportFormatError: not a graspkit npz, unknown version, missing or extra keys.
        ShapeError, NotARotationError, NonFiniteError, WidthError: invalid arrays.
    """
    where = str(path)
    arrays = _load_npz(path)
    if _scalar_str(arrays, "format", where) != GRASPS_FORMAT:
        raise ExportFormatError(f"{where}: format is {arrays['format']!s}, expected {GRASPS_FORMAT!r}")
    version = int(np.asarray(arrays.get("format_version", -1)))
    if version != GRASPS_FORMAT_VERSION:
        raise ExportFormatError(f"{where}: format_version {version} is not supported (only {GRASPS_FORMAT_VERSION})")
    allowed = {"format", "format_version", "frame", "gripper", "gripper_name", "poses", "widths", "scores", "contacts"}
    extra = sorted(set(arrays) - allowed)
    missing = sorted({"poses", "widths", "frame", "gripper"} - set(arrays))
    if extra or missing:
        raise ExportFormatError(f"{where}: unexpected keys {extra}, missing keys {missing}")
    gripper = _gripper_from_json(_scalar_str(arrays, "gripper", where), where)
    return GraspSet(
        poses=arrays["poses"],
        widths=arrays["widths"],
        frame=_scalar_str(arrays, "frame", where),
        scores=arrays.get("scores"),
        contacts=arrays.get("contacts"),
        gripper=gripper,
    )


# ============================================================================================ JSON
def grasps_to_json_dict(grasps: GraspSet, *, gripper: ParallelJawGripper | None = None) -> dict[str, Any]:
    """The JSON document of ``grasps`` (module docstring): frame, units and convention stated,
    one entry per grasp with its 4x4 ``pose`` (rows), ``width``, ``score`` (``null`` if unscored)
    and ``contacts`` ``[P1, P2]`` when the set has them. Floats are Python floats, which JSON
    round-trips exactly."""
    g = _numpy_set(grasps, "grasps_to_json_dict")
    grip = _gripper_of(g, gripper)
    poses = np.asarray(g.poses, dtype=np.float64).tolist()
    widths = np.asarray(g.widths, dtype=np.float64).tolist()
    scores = [None] * len(g) if g.scores is None else np.asarray(g.scores, dtype=np.float64).tolist()
    entries: list[dict[str, Any]] = [{"pose": p, "width": w, "score": s} for p, w, s in zip(poses, widths, scores)]
    if g.contacts is not None:
        for e, c in zip(entries, np.asarray(g.contacts, dtype=np.float64).tolist()):
            e["contacts"] = c
    return {
        "format": GRASPS_FORMAT,
        "format_version": GRASPS_FORMAT_VERSION,
        "frame": g.frame,
        "units": dict(_UNITS),
        "convention": _CONVENTION,
        "gripper": grip.model_dump(mode="json"),
        "num_grasps": len(g),
        "grasps": entries,
    }


def grasps_from_json_dict(doc: Mapping[str, Any], where: str = "<json>") -> GraspSet:
    """Invert :func:`grasps_to_json_dict` (float64 arrays).

    Raises:
        ExportFormatError: wrong format/version, missing keys, grasps that mix scored and
            unscored entries or with and without contacts, entries with unknown keys.
        ShapeError, NotARotationError, NonFiniteError, WidthError: invalid numbers.
    """
    if not isinstance(doc, Mapping):
        raise ExportFormatError(f"{where}: expected a JSON object, got {type(doc).__name__}")
    if doc.get("format") != GRASPS_FORMAT or doc.get("format_version") != GRASPS_FORMAT_VERSION:
        raise ExportFormatError(
            f"{where}: format {doc.get('format')!r} version {doc.get('format_version')!r}; expected "
            f"{GRASPS_FORMAT!r} version {GRASPS_FORMAT_VERSION}"
        )
    missing = [k for k in ("frame", "gripper", "grasps") if k not in doc]
    if missing:
        raise ExportFormatError(f"{where}: missing keys {missing}")
    try:
        gripper = ParallelJawGripper.model_validate(doc["gripper"])
    except ValueError as e:
        raise ExportFormatError(f"{where}: gripper: {e}") from e
    entries = doc["grasps"]
    if not isinstance(entries, list):
        raise ExportFormatError(f"{where}: 'grasps' must be a list")
    for i, e in enumerate(entries):
        keys = set(e) if isinstance(e, Mapping) else None
        if keys is None or not {"pose", "width", "score"} <= keys or keys - {"pose", "width", "score", "contacts"}:
            raise ExportFormatError(f"{where}: grasps[{i}] must have keys pose, width, score (and contacts), got {e!r}")
    n = len(entries)
    scored = {e["score"] is not None for e in entries}
    with_contacts = {"contacts" in e for e in entries}
    if len(scored) > 1 or len(with_contacts) > 1:
        raise ExportFormatError(f"{where}: grasps mix scored and unscored entries or entries with and without contacts")
    try:
        poses = np.array([e["pose"] for e in entries], dtype=np.float64).reshape(n, 4, 4)
        widths = np.array([e["width"] for e in entries], dtype=np.float64).reshape(n)
        scores = np.array([e["score"] for e in entries], dtype=np.float64) if scored == {True} else None
        contacts = (
            np.array([e["contacts"] for e in entries], dtype=np.float64).reshape(n, 2, 3)
            if with_contacts == {True}
            else None
        )
    except (TypeError, ValueError) as e:
        raise ShapeError(f"{where}: grasps: a pose is not 4x4, a width not a number or contacts not 2x3 ({e})") from e
    return GraspSet(
        poses=poses, widths=widths, frame=str(doc["frame"]), scores=scores, contacts=contacts, gripper=gripper
    )


def save_grasps_json(path: str | os.PathLike, grasps: GraspSet, *, gripper: ParallelJawGripper | None = None) -> Path:
    """Write :func:`grasps_to_json_dict` atomically (UTF-8, indented; NaN is refused)."""
    return atomic_write_json(path, grasps_to_json_dict(grasps, gripper=gripper), allow_nan=False)


def load_grasps_json(path: str | os.PathLike) -> GraspSet:
    """Read a file written by :func:`save_grasps_json`."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ExportFormatError(f"{path}: invalid JSON ({e})") from e
    return grasps_from_json_dict(doc, str(path))


# ============================================================================================ GraspNet
def to_graspnet_array(
    grasps: GraspSet,
    *,
    T_target_from_frame: Any = None,
    target_frame: str | None = None,
    height: float = GRASPNET_DEFAULT_HEIGHT,
    object_ids: Any = None,
    gripper: ParallelJawGripper | None = None,
) -> np.ndarray:
    """GraspNet-1Billion's ``(N, 17)`` grasp array of ``grasps`` (mapping in the module docstring).

    Args:
        grasps: scored grasps (GraspNet needs a score per grasp).
        T_target_from_frame: optional ``(4, 4)`` transform into the frame the array should be in
            (GraspNet's evaluation: the camera frame, so ``T_cam_from_base`` for base-frame grasps).
        target_frame: the name of that frame (required with ``T_target_from_frame``).
        height: column 2, metres (graspnetAPI's default 0.02).
        object_ids: ``(N,)`` integers for column 16, default ``-1``.
        gripper: gripper geometry (default: the set's, else the Panda): gives ``contact_depth``
            (translation) and ``fingertip_depth - contact_depth`` (depth).

    Returns:
        ``(N, 17)`` array in the poses' dtype (numpy), frame = the set's frame (or ``target_frame``).

    Raises:
        FieldError: an unscored set, a bad ``height``/``object_ids``, or a transform without a frame name.

    Example:
        >>> g = GraspSet(np.eye(4)[None], np.array([0.04]), "camera", scores=np.array([0.9]))
        >>> a = to_graspnet_array(g)
        >>> a[0, 4:13].reshape(3, 3).tolist(), a[0, 13:16].tolist()
        ([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], [0.0, 0.0, 0.1034])
    """
    g = _in_frame(_numpy_set(grasps, "to_graspnet_array"), T_target_from_frame, target_frame, "to_graspnet_array")
    if g.scores is None:
        raise FieldError("to_graspnet_array: the grasps have no scores (GraspNet needs one); use grasps.with_scores()")
    if not (np.isfinite(height) and height > 0):
        raise FieldError(f"to_graspnet_array: height must be a finite number > 0 m, got {height!r}")
    grip = _gripper_of(g, gripper)
    n = len(g)
    dtype = g.poses.dtype
    if object_ids is None:
        ids = np.full(n, -1.0, dtype=dtype)
    else:
        ids_in = np.asarray(to_numpy(object_ids))
        if ids_in.shape != (n,) or (ids_in.dtype.kind not in "iu" and not np.all(ids_in == np.round(ids_in))):
            raise FieldError(f"to_graspnet_array: object_ids must be ({n},) integers, got {ids_in.dtype}{ids_in.shape}")
        ids = ids_in.astype(dtype)
    R_gn = g.rotations @ GRASPNET_FROM_CANONICAL.astype(dtype)
    out = np.empty((n, 17), dtype=dtype)
    out[:, 0] = g.scores
    out[:, 1] = g.widths
    out[:, 2] = height
    out[:, 3] = grip.fingertip_depth - grip.contact_depth
    out[:, 4:13] = R_gn.reshape(n, 9)
    out[:, 13:16] = g.centers(grip)
    out[:, 16] = ids
    return out


def from_graspnet_array(
    array: Any,
    frame: str,
    *,
    gripper: ParallelJawGripper | None = None,
    anchor: Literal["fingertips", "center"] = "fingertips",
    rotation_atol: float | None = None,
) -> GraspNetRecords:
    """Grasps from a GraspNet-1Billion ``(N, 17)`` array (the inverse of :func:`to_graspnet_array`).

    Args:
        array: ``(N, 17)`` float array (numpy or torch).
        frame: the frame the array is in (GraspNet's files: ``"camera"``).
        gripper: the gripper the GraspSet is for (default Panda); widths above its maximum raise.
        anchor: ``"fingertips"``: ``t = translation + (depth - fingertip_depth) * approach`` (keeps
            graspnetAPI's fingertip point); ``"center"``: ``t = translation - contact_depth *
            approach`` (translation = contact-baseline centre). Identical for arrays written by
            :func:`to_graspnet_array` with the same gripper.
        rotation_atol: tolerance of the rotation check (default by dtype: 1e-8 float64, 1e-4
            float32). Rotations passing a looser tolerance are projected onto SO(3) (SVD).

    Raises:
        ShapeError, NonFiniteError: not ``(N, 17)``, or NaN/inf.
        NotARotationError: a rotation (columns 4:13) is not proper within the tolerance.
        FieldError: a non-integer object id, a negative depth or height, an unknown anchor.
        WidthError: a width outside ``[0, gripper.max_width]``.
    """
    a = np.asarray(to_numpy(array))
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    check_shape(a, (17,), "graspnet array", batch_ndim=1)
    check_finite(a, "graspnet array")
    if anchor not in ("fingertips", "center"):
        raise FieldError(f"from_graspnet_array: anchor must be 'fingertips' or 'center', got {anchor!r}")
    grip = gripper or ParallelJawGripper.panda()
    n = a.shape[0]
    heights, depths, ids = a[:, 2], a[:, 3], a[:, 16]
    for name, col in (("height (column 2)", heights), ("depth (column 3)", depths)):
        if (col < 0).any():
            raise FieldError(f"graspnet array: negative {name} at rows {format_indices(col < 0)}")
    fractional = ids != np.round(ids)
    if fractional.any():
        raise FieldError(f"graspnet array: non-integer object_id (column 16) at rows {format_indices(fractional)}")
    R_gn = a[:, 4:13].reshape(n, 3, 3)
    check_rotation(R_gn, "graspnet array rotation (columns 4:13)", atol=rotation_atol)
    if rotation_atol is not None:
        U, _, Vt = np.linalg.svd(R_gn)
        R_gn = U @ Vt  # det stays +1: the check above bounds |det - 1|
    R = R_gn @ GRASPNET_FROM_CANONICAL.T.astype(a.dtype)
    approach = R[:, :, 2]
    translation = a[:, 13:16]
    if anchor == "fingertips":
        t = translation + (depths - grip.fingertip_depth)[:, None] * approach
    else:
        t = translation - grip.contact_depth * approach
    poses = se3.pose_from_rotmat_translation(R, t)
    widths = a[:, 1].copy()
    grasps = GraspSet(
        poses=poses,
        widths=widths,
        frame=frame,
        scores=a[:, 0].copy(),
        contacts=grip.contact_points(poses, widths),
        gripper=grip,
    )
    return GraspNetRecords(grasps=grasps, object_ids=ids.astype(np.int64), heights=heights.copy(), depths=depths.copy())


def save_graspnet(path: str | os.PathLike, grasps: GraspSet, **kwargs: Any) -> Path:
    """Write :func:`to_graspnet_array` as a ``.npy`` file (graspnetAPI ``GraspGroup.save_npy``
    layout, loadable with ``GraspGroup().from_npy(path)``), atomically. ``kwargs`` go to
    :func:`to_graspnet_array`. The array carries no frame: record it next to the file."""
    array = to_graspnet_array(grasps, **kwargs)
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return atomic_write_bytes(path, buf.getvalue())


def load_graspnet(path: str | os.PathLike, frame: str, **kwargs: Any) -> GraspNetRecords:
    """Read a GraspNet ``.npy`` grasp array (``kwargs`` as :func:`from_graspnet_array`)."""
    try:
        array = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as e:
        raise ExportFormatError(f"{path}: not a readable .npy array ({type(e).__name__}: {e})") from e
    return from_graspnet_array(array, frame, **kwargs)


# ============================================================================================ ACRONYM
def to_acronym_arrays(
    grasps: GraspSet,
    *,
    T_target_from_frame: Any = None,
    target_frame: str | None = None,
    success: Any = None,
    object_file: str = "",
    object_scale: float = 1.0,
    gripper: ParallelJawGripper | None = None,
) -> dict[str, np.ndarray]:
    """ACRONYM-style arrays of ``grasps`` (keys :data:`ACRONYM_KEYS`, module docstring).

    Args:
        grasps: the grasps; their canonical poses are ACRONYM's Panda poses as they are.
        T_target_from_frame, target_frame: optional conversion first (ACRONYM proper: into the
            object's mesh frame, ``T_obj_from_<frame>``, ``target_frame="object"``).
        success: optional ``(N,)`` bools/0-1 for ``grasps/qualities/flex/object_in_gripper``.
        object_file, object_scale: ``object/file`` and ``object/scale``.
        gripper: gripper recorded in ``graspkit/gripper`` (default: the set's, else the Panda).

    Returns:
        ``{key: array}``; strings are 0-d unicode arrays.
    """
    g = _in_frame(_numpy_set(grasps, "to_acronym_arrays"), T_target_from_frame, target_frame, "to_acronym_arrays")
    if not (np.isfinite(object_scale) and object_scale > 0):
        raise FieldError(f"to_acronym_arrays: object_scale must be a finite number > 0, got {object_scale!r}")
    out: dict[str, np.ndarray] = {
        ACRONYM_KEYS["transforms"]: np.asarray(g.poses),
        ACRONYM_KEYS["widths"]: np.asarray(g.widths),
        ACRONYM_KEYS["object_file"]: np.array(str(object_file)),
        ACRONYM_KEYS["object_scale"]: np.array(float(object_scale)),
        ACRONYM_KEYS["frame"]: np.array(g.frame),
        ACRONYM_KEYS["gripper"]: np.array(_gripper_json(_gripper_of(g, gripper))),
    }
    if g.scores is not None:
        out[ACRONYM_KEYS["score"]] = np.asarray(g.scores)
    if success is not None:
        s = np.asarray(to_numpy(success))
        if s.shape != (len(g),) or not np.isin(s, (0, 1)).all():
            raise FieldError(f"to_acronym_arrays: success must be ({len(g)},) booleans or 0/1, got {s.dtype} {s.shape}")
        out[ACRONYM_KEYS["success"]] = s.astype(np.int8)
    return out


def from_acronym_arrays(
    arrays: Mapping[str, Any], *, widths: Any = None, where: str = "<acronym>"
) -> tuple[GraspSet, dict[str, Any]]:
    """Grasps from ACRONYM-style arrays (graspkit's or ACRONYM's own keys).

    Widths: ``grasps/widths`` when present, else ``widths`` if given, else the gripper's maximum
    opening (ACRONYM grasps are executed by closing a fully open hand). The frame is
    ``graspkit/frame`` when present, else ``"object"`` (ACRONYM's). Scores from
    ``grasps/qualities/graspkit/score`` when present.

    Returns:
        ``(grasps, info)`` with ``info`` = ``{"success": (N,) int8 or None, "object_file": str,
        "object_scale": float}``.
    """
    if ACRONYM_KEYS["transforms"] not in arrays:
        raise ExportFormatError(f"{where}: missing {ACRONYM_KEYS['transforms']!r} (have {sorted(arrays)})")
    poses = np.asarray(arrays[ACRONYM_KEYS["transforms"]])
    gripper = (
        _gripper_from_json(_scalar_str(arrays, ACRONYM_KEYS["gripper"], where), where)
        if ACRONYM_KEYS["gripper"] in arrays
        else ParallelJawGripper.panda()
    )
    frame = _scalar_str(arrays, ACRONYM_KEYS["frame"], where) if ACRONYM_KEYS["frame"] in arrays else "object"
    n = poses.shape[0] if poses.ndim == 3 else -1
    if ACRONYM_KEYS["widths"] in arrays:
        w = np.asarray(arrays[ACRONYM_KEYS["widths"]])
    elif widths is not None:
        w = np.asarray(to_numpy(widths), dtype=np.float64)
    else:
        w = np.full(max(n, 0), gripper.max_width)
    score = arrays.get(ACRONYM_KEYS["score"])
    grasps = GraspSet(
        poses=poses, widths=w, frame=frame, scores=None if score is None else np.asarray(score), gripper=gripper
    )
    success = arrays.get(ACRONYM_KEYS["success"])
    info = {
        "success": None if success is None else np.asarray(success).astype(np.int8),
        "object_file": _scalar_str(arrays, ACRONYM_KEYS["object_file"], where)
        if ACRONYM_KEYS["object_file"] in arrays
        else "",
        "object_scale": float(np.asarray(arrays.get(ACRONYM_KEYS["object_scale"], 1.0))),
    }
    return grasps, info


def _is_hdf5(path: Path) -> bool:
    return path.suffix.lower() in (".h5", ".hdf5")


def _require_h5py(path: Path) -> Any:
    try:
        import h5py
    except ImportError as e:
        raise ExportFormatError(
            f"{path}: writing/reading HDF5 needs h5py, which is not installed; use an .npz path (same keys) "
            "or `pip install h5py`"
        ) from e
    return h5py


def save_acronym(path: str | os.PathLike, grasps: GraspSet, **kwargs: Any) -> Path:
    """Write :func:`to_acronym_arrays` atomically: HDF5 for ``.h5``/``.hdf5`` paths (needs h5py),
    else an npz archive with the same key names."""
    path = Path(path)
    arrays = to_acronym_arrays(grasps, **kwargs)
    if not _is_hdf5(path):
        return atomic_save_npz(path, **arrays)
    h5py = _require_h5py(path)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        for key, value in arrays.items():
            f[key] = value.item() if value.dtype.kind == "U" else value
    return atomic_write_bytes(path, buf.getvalue())


def load_acronym(path: str | os.PathLike, *, widths: Any = None) -> tuple[GraspSet, dict[str, Any]]:
    """Read an ACRONYM-style file (``.h5`` with h5py, else npz): see :func:`from_acronym_arrays`."""
    path = Path(path)
    if not _is_hdf5(path):
        return from_acronym_arrays(_load_npz(path), widths=widths, where=str(path))
    h5py = _require_h5py(path)
    arrays: dict[str, Any] = {}
    with h5py.File(path, "r") as f:

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                value = obj[()]
                arrays[name] = np.array(value.decode() if isinstance(value, bytes) else value)

        f.visititems(visit)
    return from_acronym_arrays(arrays, widths=widths, where=str(path))
