"""Metrics of a MonoGraspNet-style pipeline on held-out generated scenes, split by material class.

Every metric is reported for ``"overall"`` and for each material class of
:data:`graspkit.data.objects.MATERIAL_CLASSES` (``normal``, ``reflective``, ``transparent``); a
ground-truth keypoint belongs to the class of its grasp's object.

Detection (the detector's keypoints against the ground-truth *valid* keypoints of the view):
    * ``kp_precision``, ``kp_recall``, ``kp_f1`` at a pixel radius ``r``. Detections and ground
      truth are matched **one-to-one** by :func:`match_keypoints`: the matching with the largest
      number of pairs at distance ``<= r`` px (ties: smallest total distance), found with the
      Hungarian algorithm (``scipy.optimize.linear_sum_assignment``). Unlike a greedy
      score-ordered matching it does not depend on the scores and never loses a pair to an
      earlier, poorer choice; detector scores only enter through the pipeline's ``top_k`` and
      ``score_threshold``.
    * per class ``c``: ``recall_c = TP_c / GT_c`` with ``TP_c`` the matched ground-truth
      keypoints of class ``c``; ``precision_c = TP_c / (TP_c + FP_c)`` where a matched detection
      counts for the class of its ground truth and an unmatched detection (``FP``) for the
      material of the surface under it (the view's instance map at the nearest pixel). Unmatched
      detections on the table or the background count only in ``"overall"``, whose precision is
      ``TP / (all detections)``.

Geometry at the ground-truth keypoints (so detection errors do not confound it): the pipeline's
fields are computed at the GT keypoints (:meth:`GraspPipeline.keypoint_fields`) and compared with
the GT fields of the representation, per keypoint, then averaged:
    * ``depth_abs_rel`` = mean ``|d - d*| / d*``; ``depth_rmse_m`` = ``sqrt(mean (d - d*)^2)`` (m);
    * ``width_err_mm`` = mean ``|w - w*|`` in mm;
    * ``angle_err_deg`` = mean ``|phi - phi*|`` in degrees (``phi`` in ``[0, pi]``: no wrap-around);
    * ``tilt_err_deg`` = mean ``| |phi - 90| - |phi* - 90| |`` in degrees: the error of the tilt from
      the top-down angle, the same for ``phi`` and its mirror ``pi - phi`` (the grasp mirrored about
      its closing axis; what a head trained with ``mirror_angles`` is judged by);
    * ``n_x_err_deg`` = mean angle between the pipeline's closing direction and the GT one
      (from the normal source, or regressed by the head with ``normal_source=none``);
    * ``normal_err_deg`` = mean angle between the normal source's map and the GT normal map at
      the keypoint's nearest pixel (``round(u), round(v)``), over keypoints whose pixel has a GT
      normal; absent (``None``) for sources without normals.

A metric with no samples (e.g. no transparent keypoint in the set, or no detection for a
precision) is ``None`` in the result and ``-`` in the table: never NaN. Counts (``n_gt``,
``n_det``, ``n_tp``, ``n_normal``) are reported with the metrics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import Array, namespace, to_numpy
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import ConfigError, FieldError, ShapeError, format_indices
from graspkit.data.objects import MATERIAL_CLASSES

__all__ = [
    "CLASS_NAMES",
    "METRIC_HEADERS",
    "METRIC_NAMES",
    "KeypointCounts",
    "angle_error_deg",
    "depth_abs_rel",
    "evaluate_pipeline",
    "flatten_metrics",
    "format_metrics_table",
    "grouped_mean",
    "keypoint_detection_counts",
    "match_keypoints",
    "summarize_keypoint_counts",
    "vector_angle_deg",
    "width_error_mm",
]

CLASS_NAMES: tuple[str, ...] = ("overall", *MATERIAL_CLASSES)
"""Rows of every metrics table: ``"overall"`` then the material classes, in index order."""

METRIC_NAMES: tuple[str, ...] = (
    "kp_precision",
    "kp_recall",
    "kp_f1",
    "depth_abs_rel",
    "depth_rmse_m",
    "width_err_mm",
    "angle_err_deg",
    "tilt_err_deg",
    "n_x_err_deg",
    "normal_err_deg",
)
"""The metrics of a class (module docstring), in table order."""

COUNT_NAMES: tuple[str, ...] = ("n_gt", "n_det", "n_tp", "n_normal")

METRIC_HEADERS: dict[str, tuple[str, str]] = {  # column header ("@r": the radius) and number format
    "n_gt": ("GT kps", "d"),
    "n_det": ("dets", "d"),
    "kp_precision": ("P@r", ".3f"),
    "kp_recall": ("R@r", ".3f"),
    "kp_f1": ("F1@r", ".3f"),
    "depth_abs_rel": ("depth abs-rel", ".4f"),
    "depth_rmse_m": ("depth RMSE (m)", ".4f"),
    "width_err_mm": ("width err (mm)", ".2f"),
    "angle_err_deg": ("angle err (deg)", ".2f"),
    "tilt_err_deg": ("tilt err (deg)", ".2f"),
    "n_x_err_deg": ("n_x err (deg)", ".2f"),
    "normal_err_deg": ("normal err (deg)", ".2f"),
}


# ----------------------------------------------------------------------------------- matching
def match_keypoints(pred: Array, gt: Array, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matching of predicted and ground-truth keypoints within ``radius`` pixels.

    The matching has the largest possible number of pairs with Euclidean distance ``<= radius``
    and, among those, the smallest total distance. It is found with the Hungarian algorithm on
    the cost ``dist`` (pairs farther than ``radius`` cost ``M = (min(P, G) + 1) (radius + 1)``,
    more than any set of admissible pairs, so a minimum-cost assignment first maximises the
    number of admissible pairs); assigned pairs beyond ``radius`` are discarded.

    Args:
        pred: ``(P, 2)`` predicted pixels ``(u, v)``.
        gt: ``(G, 2)`` ground-truth pixels ``(u, v)``.
        radius: match radius in pixels, ``>= 0`` (inclusive).
    Returns:
        ``(pred_index, gt_index)``: int64 arrays of equal length ``TP``, sorted by ``pred_index``.
    Raises:
        ShapeError, NonFiniteError: bad shapes or NaN/inf. ConfigError: bad radius.

    Example:
        >>> match_keypoints(np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([[9.0, 0.0]]), 2.0)
        (array([1]), array([0]))
    """
    if not (isinstance(radius, (int, float)) and not isinstance(radius, bool) and math.isfinite(radius)):
        raise ConfigError(f"radius: expected a finite number of pixels, got {radius!r}")
    if radius < 0:
        raise ConfigError(f"radius: must be >= 0 px, got {radius}")
    p = np.asarray(to_numpy(pred), dtype=np.float64)
    g = np.asarray(to_numpy(gt), dtype=np.float64)
    check_shape(p, (2,), "pred", batch_ndim=1)
    check_shape(g, (2,), "gt", batch_ndim=1)
    check_finite(p, "pred")
    check_finite(g, "gt")
    empty = np.zeros(0, dtype=np.int64)
    if len(p) == 0 or len(g) == 0:
        return empty, empty.copy()
    from scipy.optimize import linear_sum_assignment

    dist = np.linalg.norm(p[:, None, :] - g[None, :, :], axis=-1)  # (P, G)
    ok = dist <= radius
    if not ok.any():
        return empty, empty.copy()
    big = (min(len(p), len(g)) + 1) * (float(radius) + 1.0)
    rows, cols = linear_sum_assignment(np.where(ok, dist, big))
    keep = ok[rows, cols]
    order = np.argsort(rows[keep], kind="stable")
    return rows[keep][order].astype(np.int64), cols[keep][order].astype(np.int64)


@dataclass
class KeypointCounts:
    """Detection counts, per material class (arrays of length ``C``) and overall.

    Attributes:
        tp: ``(C,)`` matched ground-truth keypoints of each class.
        fp: ``(C,)`` unmatched detections on a surface of each class.
        gt: ``(C,)`` ground-truth keypoints of each class.
        n_det: all detections (including those on the table or the background).
    """

    tp: np.ndarray
    fp: np.ndarray
    gt: np.ndarray
    n_det: int = 0

    @classmethod
    def zeros(cls, n_classes: int = len(MATERIAL_CLASSES)) -> KeypointCounts:
        z = np.zeros(n_classes, dtype=np.int64)
        return cls(z, z.copy(), z.copy(), 0)

    def __add__(self, other: KeypointCounts) -> KeypointCounts:
        return KeypointCounts(self.tp + other.tp, self.fp + other.fp, self.gt + other.gt, self.n_det + other.n_det)


def _class_array(x: Array, n: int, name: str, n_classes: int, *, allow_background: bool) -> np.ndarray:
    a = np.asarray(to_numpy(x))
    if a.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), got {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise FieldError(f"{name}: expected integer class indices, got dtype {a.dtype}")
    a = a.astype(np.int64)
    lo = -1 if allow_background else 0
    bad = (a < lo) | (a >= n_classes)
    if bad.any():
        raise FieldError(f"{name}: class index outside [{lo}, {n_classes}) at {format_indices(bad)}")
    return a


def keypoint_detection_counts(
    pred: Array,
    gt: Array,
    radius: float,
    *,
    gt_class: Array,
    pred_class: Array,
    n_classes: int = len(MATERIAL_CLASSES),
) -> KeypointCounts:
    """Counts of one image for :func:`summarize_keypoint_counts` (matching: :func:`match_keypoints`).

    Args:
        pred: ``(P, 2)`` detections ``(u, v)`` px.
        gt: ``(G, 2)`` ground-truth keypoints ``(u, v)`` px.
        radius: match radius in pixels.
        gt_class: ``(G,)`` material class index of each ground-truth keypoint (``0 .. C-1``).
        pred_class: ``(P,)`` material class of the surface under each detection, ``-1`` for the
            table / background; used only for unmatched detections.
        n_classes: ``C``.
    Returns:
        :class:`KeypointCounts`.
    """
    pi, gi = match_keypoints(pred, gt, radius)
    n_pred, n_gt = int(np.shape(pred)[0]), int(np.shape(gt)[0])
    gc = _class_array(gt_class, n_gt, "gt_class", n_classes, allow_background=False)
    pc = _class_array(pred_class, n_pred, "pred_class", n_classes, allow_background=True)
    unmatched = np.ones(n_pred, dtype=bool)
    unmatched[pi] = False
    fp_class = pc[unmatched]
    return KeypointCounts(
        tp=np.bincount(gc[gi], minlength=n_classes).astype(np.int64),
        fp=np.bincount(fp_class[fp_class >= 0], minlength=n_classes).astype(np.int64),
        gt=np.bincount(gc, minlength=n_classes).astype(np.int64),
        n_det=n_pred,
    )


def _ratio(num: float, den: float) -> float | None:
    return float(num) / float(den) if den > 0 else None


def _f1(p: float | None, r: float | None) -> float | None:
    if p is None or r is None:
        return None
    return 0.0 if p + r == 0 else 2.0 * p * r / (p + r)


def summarize_keypoint_counts(counts: KeypointCounts) -> dict[str, dict[str, Any]]:
    """Precision, recall and F1 per class and overall (module docstring) from accumulated counts.

    Returns:
        ``{class: {"kp_precision", "kp_recall", "kp_f1", "n_gt", "n_det", "n_tp"}}`` for every
        name of :data:`CLASS_NAMES`; ratios with a zero denominator are ``None``.
    """
    tp, fp, gt = counts.tp, counts.fp, counts.gt
    out: dict[str, dict[str, Any]] = {}
    n_tp = int(tp.sum())
    p, r = _ratio(n_tp, counts.n_det), _ratio(n_tp, int(gt.sum()))
    out["overall"] = {
        "kp_precision": p, "kp_recall": r, "kp_f1": _f1(p, r),
        "n_gt": int(gt.sum()), "n_det": int(counts.n_det), "n_tp": n_tp,
    }  # fmt: skip
    for c, name in enumerate(CLASS_NAMES[1:][: len(tp)]):
        p, r = _ratio(tp[c], tp[c] + fp[c]), _ratio(tp[c], gt[c])
        out[name] = {
            "kp_precision": p, "kp_recall": r, "kp_f1": _f1(p, r),
            "n_gt": int(gt[c]), "n_det": int(tp[c] + fp[c]), "n_tp": int(tp[c]),
        }  # fmt: skip
    return out


# ----------------------------------------------------------------------------------- per-keypoint errors
def _pair(pred: Array, gt: Array, trailing: tuple[int, ...], names: tuple[str, str]) -> tuple[Array, Array, Any]:
    xp = namespace(pred, gt)
    check_shape(pred, trailing, names[0])
    check_shape(gt, trailing, names[1])
    if tuple(pred.shape) != tuple(gt.shape):
        raise ShapeError(f"{names[0]}: shape {tuple(pred.shape)} differs from {names[1]} {tuple(gt.shape)}")
    check_finite(pred, names[0])
    check_finite(gt, names[1])
    return pred, gt, xp


def depth_abs_rel(pred: Array, gt: Array) -> Array:
    """Per-keypoint absolute relative depth error ``|d - d*| / d*`` (dimensionless).

    Args:
        pred: ``(...)`` predicted depths, m.
        gt: ``(...)`` ground-truth depths, m, ``> 0``.
    Raises:
        FieldError: a ground-truth depth ``<= 0``.
    """
    pred, gt, xp = _pair(pred, gt, (), ("pred", "gt"))
    bad = to_numpy(gt <= 0)
    if bad.any():
        raise FieldError(f"gt: depths must be > 0 m, not at {format_indices(bad.reshape(-1))}")
    return xp.abs(pred - gt) / gt


def width_error_mm(pred: Array, gt: Array) -> Array:
    """Per-keypoint absolute width error in millimetres, ``1000 |w - w*|`` (inputs in metres)."""
    pred, gt, xp = _pair(pred, gt, (), ("pred", "gt"))
    return 1000.0 * xp.abs(pred - gt)


def angle_error_deg(pred: Array, gt: Array) -> Array:
    """Per-keypoint absolute angle error in degrees, ``|phi - phi*| * 180 / pi`` (inputs in radians).

    No wrap-around: MonoGraspNet's dihedral angle lives in ``[0, pi]``.
    """
    pred, gt, xp = _pair(pred, gt, (), ("pred", "gt"))
    return xp.abs(pred - gt) * (180.0 / math.pi)


def vector_angle_deg(a: Array, b: Array) -> Array:
    """Angle between ``(..., 3)`` vectors in degrees, ``atan2(|a x b|, a . b)`` (accurate near 0 and
    180 degrees; the vectors need not be unit).

    Raises:
        FieldError: a zero vector (the angle is undefined).
    """
    a, b, xp = _pair(a, b, (3,), ("a", "b"))
    zero = to_numpy((se3.dot(a, a) == 0) | (se3.dot(b, b) == 0))
    if zero.any():
        raise FieldError(f"vector_angle_deg: zero vectors at {format_indices(zero.reshape(-1))}")
    c = se3.cross(a, b)
    return xp.atan2(xp.sqrt(se3.dot(c, c)), se3.dot(a, b)) * (180.0 / math.pi)


def grouped_mean(values: Array, groups: Array, n_groups: int) -> tuple[list[float | None], np.ndarray]:
    """Mean of ``values`` overall and per group, vectorised (``numpy.bincount``).

    Args:
        values: ``(N,)`` numbers.
        groups: ``(N,)`` integer group of each value in ``[0, n_groups)``.
        n_groups: number of groups.
    Returns:
        ``(means, counts)``: ``n_groups + 1`` entries each, index 0 overall, then group ``g`` at
        ``g + 1``; the mean of an empty group is ``None``.
    """
    v = np.asarray(to_numpy(values), dtype=np.float64)
    check_shape(v, (), "values", batch_ndim=1)
    check_finite(v, "values")
    g = _class_array(groups, len(v), "groups", n_groups, allow_background=False)
    sums = np.concatenate([[v.sum()], np.bincount(g, weights=v, minlength=n_groups)])
    counts = np.concatenate([[len(v)], np.bincount(g, minlength=n_groups)]).astype(np.int64)
    return [float(s) / int(n) if n else None for s, n in zip(sums, counts)], counts


# ----------------------------------------------------------------------------------- evaluation
@dataclass
class _Accumulator:
    counts: KeypointCounts = field(default_factory=KeypointCounts.zeros)
    per_kp: dict[str, list[np.ndarray]] = field(default_factory=dict)
    groups: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def add(self, name: str, values: np.ndarray, groups: np.ndarray) -> None:
        self.per_kp.setdefault(name, []).append(np.asarray(values, dtype=np.float64).reshape(-1))
        self.groups.setdefault(name, []).append(np.asarray(groups, dtype=np.int64).reshape(-1))

    def means(self, name: str) -> tuple[list[float | None], np.ndarray] | None:
        if name not in self.per_kp:
            return None
        return grouped_mean(np.concatenate(self.per_kp[name]), np.concatenate(self.groups[name]), len(MATERIAL_CLASSES))


def _object_material_lut(scene_dir: Path, cache: dict[Path, np.ndarray]) -> np.ndarray:
    """``lut[instance + 1]`` = material class of the surface (``-1`` nothing / table) of the scene
    folder ``scene_dir``."""
    if scene_dir not in cache:
        from graspkit.data.format import load_scene

        manifest = load_scene(scene_dir, verify=False).manifest
        mats = [MATERIAL_CLASSES.index(o.material) for o in manifest.objects]
        cache[scene_dir] = np.array([-1, -1, *mats], dtype=np.int64)
    return cache[scene_dir]


def _root_dataset(dataset: Any) -> Any:
    base = dataset
    while not hasattr(base, "root") and hasattr(base, "dataset"):  # torch Subset / wrappers
        base = base.dataset
    if not hasattr(base, "root"):
        raise ConfigError("evaluate_pipeline: needs a GraspSceneDataset (or a Subset of one) for the scene materials")
    return base


def evaluate_pipeline(
    pipeline: Any,
    dataset: Any,
    *,
    radius_px: float = 4.0,
    batch_size: int = 4,
    device: Any = None,
    num_workers: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """All metrics of the module docstring for ``pipeline`` on ``dataset``.

    The pipeline runs in eval mode without autograd (its previous mode is restored): the detector
    with the pipeline's ``top_k`` / ``score_threshold`` for the detection metrics, and the fields
    at the *ground-truth* keypoints (:meth:`GraspPipeline.keypoint_fields`) for the geometry
    metrics. Only fields the representation has are evaluated, found by role (``depth``, ``width``,
    ``angle``, ``closing_direction``: MonoGraspNet's ``d``, ``w``, ``phi``, ``n_x``).

    Args:
        pipeline: a :class:`graspkit.pipeline.GraspPipeline`.
        dataset: a :class:`graspkit.data.dataset.GraspSceneDataset` (or a ``Subset`` of one) built
            with the pipeline's representation.
        radius_px: keypoint match radius in pixels.
        batch_size: images per forward pass.
        device: where to run (default: the pipeline's parameters' device, else CPU).
        num_workers: DataLoader workers.
        progress: show a tqdm bar.
    Returns:
        JSON-able ``{"radius_px", "n_images", "classes": CLASS_NAMES, "metrics": {class: {metric
        or count: value}}}``; undefined metrics are ``None``.
    """
    import torch
    from torch.utils.data import DataLoader

    from graspkit.components.layers import eval_mode
    from graspkit.data.dataset import collate_grasp_scenes, move_to_device

    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size: expected a positive integer, got {batch_size!r}")
    match_keypoints(np.zeros((0, 2)), np.zeros((0, 2)), radius_px)  # validates the radius early
    base = _root_dataset(dataset)
    # metrics by field role (graspkit.core.roles), never by a representation's field names
    by_role = {f.role: f.name for f in pipeline.representation.fields if f.role is not None}
    if device is None:
        param = next(iter(pipeline.parameters()), None)
        device = param.device if param is not None else torch.device("cpu")
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate_grasp_scenes,
                        num_workers=num_workers)  # fmt: skip
    acc = _Accumulator()
    luts: dict[Path, np.ndarray] = {}
    n_images = 0
    with eval_mode(pipeline):
        iterator: Any = loader
        if progress:
            from tqdm.auto import tqdm

            iterator = tqdm(loader, desc="evaluate", unit="batch")
        with torch.no_grad():
            for raw in iterator:
                batch = move_to_device(raw, device)
                image = batch["image"]
                n_images += image.shape[0]
                mask = batch["keypoint_mask"]
                kps = batch["keypoints"][mask]
                bidx = torch.nonzero(mask, as_tuple=True)[0]
                material = batch["material"][mask].cpu().numpy()
                _add_detection_counts(acc, pipeline, batch, raw["instance"].numpy(), base, luts, radius_px)
                if kps.shape[0]:
                    _add_geometry_errors(acc, pipeline, batch, kps, bidx, material, by_role)

    return {"radius_px": float(radius_px), "n_images": n_images, "classes": list(CLASS_NAMES),
            "metrics": _summarize(acc)}  # fmt: skip


def _add_detection_counts(
    acc: _Accumulator,
    pipeline: Any,
    batch: Mapping[str, Any],
    instance: np.ndarray,
    base: Any,
    luts: dict[Path, np.ndarray],
    radius_px: float,
) -> None:
    """Run the detector on the batch and add its per-class match counts against the GT keypoints
    (a detection's class is the material of the surface it lies on, ``instance (B, H, W)``)."""
    import torch

    image = batch["image"]
    B, _, H, W = image.shape
    detect_kw: dict[str, Any] = {"top_k": pipeline.top_k, "threshold": pipeline.score_threshold}
    if set(pipeline.detector.consumes) - {"image"}:
        detect_kw["batch"] = batch
    dets = pipeline.detector.detect(image, **detect_kw)
    mask = batch["keypoint_mask"]
    kps_np = batch["keypoints"][mask].double().cpu().numpy()
    bidx_np = torch.nonzero(mask, as_tuple=True)[0].cpu().numpy()
    material = batch["material"][mask].cpu().numpy()
    for b in range(B):
        det_kp = dets[b].keypoints.double().cpu().numpy()
        scene_dir = (batch.get("scene_dir") or [None] * B)[b]  # hand-made batches: a folder of base.root
        lut = _object_material_lut(Path(scene_dir) if scene_dir else base.root / batch["scene_id"][b], luts)
        ui = np.clip(np.rint(det_kp[:, 0]), 0, W - 1).astype(np.int64)
        vi = np.clip(np.rint(det_kp[:, 1]), 0, H - 1).astype(np.int64)
        surface = lut[instance[b, vi, ui] + 1]
        sel = bidx_np == b
        acc.counts = acc.counts + keypoint_detection_counts(
            det_kp, kps_np[sel], radius_px, gt_class=material[sel], pred_class=surface
        )


def _add_geometry_errors(
    acc: _Accumulator,
    pipeline: Any,
    batch: Mapping[str, Any],
    kps: Any,
    bidx: Any,
    material: np.ndarray,
    by_role: Mapping[str, str],
) -> None:
    """Add the field errors at the ground-truth keypoints ``kps (K, 2)`` of images ``bidx (K,)``:
    depth, width, angle and closing direction found by field role, and the normal map's error at
    the nearest pixel."""
    mask = batch["keypoint_mask"]
    normal_out = pipeline.normal_maps(batch)
    fields, _ = pipeline.keypoint_fields(batch, kps, bidx, normal_out)
    gt = {k: v[mask].double().cpu().numpy() for k, v in batch["fields"].items()}
    pred = {k: v.double().cpu().numpy() for k, v in fields.items()}
    if "depth" in by_role:
        d = by_role["depth"]
        acc.add("depth_abs_rel", depth_abs_rel(pred[d], gt[d]), material)
        acc.add("depth_sq_m2", (pred[d] - gt[d]) ** 2, material)
    if "width" in by_role:
        w = by_role["width"]
        acc.add("width_err_mm", width_error_mm(pred[w], gt[w]), material)
    if "angle" in by_role:
        a = by_role["angle"]
        acc.add("angle_err_deg", angle_error_deg(pred[a], gt[a]), material)
        acc.add("tilt_err_deg", angle_error_deg(np.abs(pred[a] - math.pi / 2), np.abs(gt[a] - math.pi / 2)), material)
    if "closing_direction" in by_role:
        c = by_role["closing_direction"]
        acc.add("n_x_err_deg", vector_angle_deg(pred[c], gt[c]), material)
    if "normals" in normal_out:
        H, W = batch["image"].shape[-2:]
        ui = kps[:, 0].round().clamp(0, W - 1).long()
        vi = kps[:, 1].round().clamp(0, H - 1).long()
        valid = batch["normal_valid"][bidx, 0, vi, ui].cpu().numpy()
        pred_n = normal_out["normals"][bidx, :, vi, ui]  # the map's value at the nearest pixel
        gt_n = batch["normals"][bidx, :, vi, ui]
        pn, gn = pred_n.double().cpu().numpy()[valid], gt_n.double().cpu().numpy()[valid]
        acc.add("normal_err_deg", vector_angle_deg(pn, gn) if len(pn) else np.zeros(0), material[valid])


def _summarize(acc: _Accumulator) -> dict[str, dict[str, Any]]:
    """Per-class counts and metric means, in :data:`COUNT_NAMES` + :data:`METRIC_NAMES` order."""
    metrics = summarize_keypoint_counts(acc.counts)
    for name in ("depth_abs_rel", "width_err_mm", "angle_err_deg", "tilt_err_deg", "n_x_err_deg", "normal_err_deg"):
        res = acc.means(name)
        for i, cls in enumerate(CLASS_NAMES):
            metrics[cls][name] = None if res is None else res[0][i]
            if name == "normal_err_deg":
                metrics[cls]["n_normal"] = 0 if res is None else int(res[1][i])
    sq = acc.means("depth_sq_m2")
    for i, cls in enumerate(CLASS_NAMES):
        metrics[cls]["depth_rmse_m"] = None if sq is None or sq[0][i] is None else math.sqrt(sq[0][i])
    return {cls: {k: metrics[cls].get(k) for k in (*COUNT_NAMES, *METRIC_NAMES)} for cls in CLASS_NAMES}


# ----------------------------------------------------------------------------------- reporting
def _fmt(value: Any, spec: str) -> str:
    if value is None:
        return "-"
    return format(value, spec)


def format_metrics_table(result: Mapping[str, Any], *, metrics: Sequence[str] | None = None) -> str:
    """Markdown table of an :func:`evaluate_pipeline` result: one row per class (overall first).

    Args:
        result: the dict :func:`evaluate_pipeline` returns (or the ``metrics.json`` it is saved as).
        metrics: columns to show (default: the counts ``n_gt``, ``n_det`` and every metric).
    """
    cols = list(metrics) if metrics is not None else ["n_gt", "n_det", *METRIC_NAMES]
    unknown = [c for c in cols if c not in METRIC_HEADERS]
    if unknown:
        raise ConfigError(f"format_metrics_table: unknown columns {unknown}; known: {list(METRIC_HEADERS)}")
    r = result.get("radius_px")
    head = [METRIC_HEADERS[c][0].replace("@r", f"@{r:g}px" if r is not None else "") for c in cols]
    lines = ["| class | " + " | ".join(head) + " |", "|---" * (len(cols) + 1) + "|"]
    for cls in result.get("classes", CLASS_NAMES):
        row = result["metrics"].get(cls, {})
        lines.append(f"| {cls} | " + " | ".join(_fmt(row.get(c), METRIC_HEADERS[c][1]) for c in cols) + " |")
    return "\n".join(lines)


def flatten_metrics(result: Mapping[str, Any]) -> dict[str, Any]:
    """``{"<class>/<metric>": value}`` of an :func:`evaluate_pipeline` result (for CSV and TensorBoard)."""
    return {f"{cls}/{k}": v for cls, row in result["metrics"].items() for k, v in row.items()}
