"""Ground-truth twins of the head's regressed fields: the diagnosis ladder's field oracle.

A :class:`~graspkit.pipeline.GraspPipeline` built with ``oracle_fields=(...)`` replaces each named
representation field of its detections by ground truth from the batch (the detector still
chooses the pixels; the other fields stay learned). "Ground truth at a detection" is defined as:

1. **Within** ``radius`` px of a labelled keypoint: that label's fields (the nearest label of the
   same image; labels at one pixel, e.g. grasps about one contact, are shared out in order: the
   ``j``-th detection at that pixel takes the ``j``-th label). At ground-truth detections
   (``detector=oracle``) this is each label itself, so an all-ground-truth pipeline decodes the
   labelled grasps exactly.
2. **Farther** from every label (a detection on the bare table, or between labels): the field
   with role ``depth`` (MonoGraspNet's ``d``) = the ground-truth depth of the visible surface at
   the detection's pixel (nearest pixel, camera ``z``, m); the field with role
   ``closing_direction`` (``n_x``) = minus the ground-truth outward normal there (the normal
   sources' rule, ``n_x = -normal(p)``); any other field (``w``, ``phi``, ...) = the nearest
   label's, the only ground truth there is. Fields are told apart by role
   (:mod:`graspkit.core.roles`), never by name: the caller names the two dense ones. So a
   detection that fires on the table becomes a grasp *on the
   table*, and the ladder charges its cost to the detector.

A detection that has no ground truth under these rules — an image without labels, a pixel without
depth (``d``) or without a normal (``n_x``) — cannot be decoded and is dropped and counted under
``"no_ground_truth"`` (:class:`~graspkit.pipeline.Prediction.dropped`).

Batch keys (the layout of :func:`graspkit.data.dataset.collate_grasp_scenes`): labels
``keypoints (B, Kmax, 2)`` px, ``keypoint_mask (B, Kmax)`` bool, ``fields``: name ->
``(B, Kmax, ...)`` (the representation's encoded labels); for the depth field also ``depth (B, 1, H, W)`` m;
for the closing direction also ``normals (B, 3, H, W)`` (OpenCV camera frame, outward) and optionally
``normal_valid (B, 1, H, W)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor

from graspkit.core.errors import ConfigError, FieldError, ShapeError

__all__ = ["DENSE_ROLES", "GROUND_TRUTH_DROP", "ground_truth_fields", "oracle_field_keys"]

DENSE_ROLES = ("depth", "closing_direction")
"""Field roles whose ground truth is defined at every pixel (from the depth and normal maps)."""

GROUND_TRUTH_DROP = "no_ground_truth"
"""The ``Prediction.dropped`` reason of detections without ground truth for an oracle field."""


def oracle_field_keys(
    names: Sequence[str], depth_field: str | None = "d", closing_field: str | None = "n_x"
) -> tuple[str, ...]:
    """Batch keys a field oracle for ``names`` reads (labels, plus the dense maps it needs)."""
    keys = ["keypoints", "keypoint_mask", "fields"]
    if depth_field is not None and depth_field in names:
        keys.append("depth")
    if closing_field is not None and closing_field in names:
        keys += ["normals", "normal_valid"]
    return tuple(keys)


def _pixel_values(maps: Tensor, keypoints: Tensor, batch_index: Tensor) -> Tensor:
    """``(K, C)`` values of ``maps (B, C, H, W)`` at the nearest pixel of each keypoint (clamped)."""
    _, _, H, W = maps.shape
    u = torch.round(keypoints[:, 0]).long().clamp(0, W - 1)
    v = torch.round(keypoints[:, 1]).long().clamp(0, H - 1)
    return maps[batch_index.long(), :, v, u]


def ground_truth_fields(
    batch: Mapping[str, Any],
    keypoints: Tensor,
    batch_index: Tensor,
    names: Sequence[str],
    *,
    radius: float = 4.0,
    depth_field: str | None = "d",
    closing_field: str | None = "n_x",
) -> tuple[dict[str, Tensor], Tensor]:
    """Ground truth of ``names`` at detections ``keypoints (K, 2)`` px of images ``batch_index (K,)``.

    Rules: module docstring; ``depth_field`` / ``closing_field`` name the representation's fields
    with roles ``depth`` / ``closing_direction`` (``None``: it has none; MonoGraspNet's ``d``, ``n_x``).

    Returns:
        ``(fields, ok)``: ``fields[name]`` ``(K, ...)`` in ``keypoints``' dtype (rows where ``ok`` is
        False are zeros) and ``ok (K,)`` bool, False where a detection has no ground truth.

    Raises:
        FieldError: the batch lacks a key the oracle needs, or a name the labels do not have.
        ShapeError: labels of the wrong shape.
        ConfigError: ``radius < 0``.
    """
    if radius < 0:
        raise ConfigError(f"oracle_radius: must be >= 0 px, got {radius}")
    for key in oracle_field_keys(names, depth_field, closing_field):
        if key not in batch and key != "normal_valid":
            raise FieldError(f"field oracle {list(names)}: batch has no {key!r} (have {sorted(batch)})")
    labels_px = torch.as_tensor(batch["keypoints"]).to(keypoints.device, keypoints.dtype)
    mask = torch.as_tensor(batch["keypoint_mask"]).to(keypoints.device).bool()
    if labels_px.ndim != 3 or labels_px.shape[-1] != 2 or tuple(mask.shape) != tuple(labels_px.shape[:2]):
        raise ShapeError(
            f"field oracle: keypoints must be (B, Kmax, 2) with keypoint_mask (B, Kmax), got "
            f"{tuple(labels_px.shape)} and {tuple(mask.shape)}"
        )
    label_fields = batch["fields"]
    missing = [n for n in names if n not in label_fields]
    if missing:
        raise FieldError(f"field oracle: the labels have no fields {missing} (have {sorted(label_fields)})")
    K = keypoints.shape[0]
    b = batch_index.to(keypoints.device).long()
    # nearest label of the same image: masked pixel distances (K, Kmax); B x Kmax is small
    dist = torch.linalg.vector_norm(keypoints[:, None, :] - labels_px[b], dim=-1)
    dist = dist.masked_fill(~mask[b], float("inf"))
    nearest_d, nearest = dist.min(dim=1) if dist.shape[1] else (dist.new_full((K,), float("inf")), b * 0)
    if dist.shape[1] and K:
        # labels sharing a pixel (grasps about one contact) tie: the j-th detection at a pixel takes the
        # j-th tied label, so ground-truth detections get their own labels, one to one
        same = (b[:, None] == b[None, :]) & (keypoints[:, None, :] == keypoints[None, :, :]).all(-1)
        occurrence = torch.tril(same, diagonal=-1).sum(dim=1)
        tied = (dist == nearest_d[:, None]) & torch.isfinite(dist)
        n_tied = tied.sum(dim=1).clamp_min(1)
        rank = torch.cumsum(tied.long(), dim=1) - 1
        pick = tied & (rank == (occurrence % n_tied)[:, None])
        nearest = torch.where(pick.any(dim=1), pick.long().argmax(dim=1), nearest)
    has_label = torch.isfinite(nearest_d)
    near = has_label & (nearest_d <= radius)
    ok = torch.ones(K, dtype=torch.bool, device=keypoints.device)
    out: dict[str, Tensor] = {}
    for name in names:
        lab = torch.as_tensor(label_fields[name]).to(keypoints.device, keypoints.dtype)
        value = lab[b, nearest] if lab.shape[1] else lab.new_zeros((K, *lab.shape[2:]))
        field_ok = has_label.clone()
        if name == depth_field:
            depth = _pixel_values(torch.as_tensor(batch["depth"]).to(keypoints.device, keypoints.dtype), keypoints, b)
            surface = depth[:, 0]
            value = torch.where(near, value, surface)
            field_ok = near | (surface > 0)
        elif name == closing_field:
            normals = torch.as_tensor(batch["normals"]).to(keypoints.device, keypoints.dtype)
            n = _pixel_values(normals, keypoints, b)
            length = torch.linalg.vector_norm(n, dim=-1)
            valid = length > 0.5
            if "normal_valid" in batch:
                nv = torch.as_tensor(batch["normal_valid"]).to(keypoints.device, keypoints.dtype)
                valid &= _pixel_values(nv if nv.ndim == 4 else nv[:, None], keypoints, b)[:, 0] > 0.5
            surface = -n / length.clamp_min(1e-12)[:, None]
            value = torch.where(near[:, None], value, surface)
            field_ok = near | valid
        ok &= field_ok
        out[name] = torch.where(ok.reshape(-1, *([1] * (value.ndim - 1))), value, torch.zeros_like(value))
    # a field checked later may clear ok; zero the rows of the earlier ones too
    return {k: torch.where(ok.reshape(-1, *([1] * (v.ndim - 1))), v, torch.zeros_like(v)) for k, v in out.items()}, ok
