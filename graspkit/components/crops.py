"""Keypoint crops: square windows of image-aligned maps around keypoints, resampled by RoI Align.

MonoGraspNet crops a window of radius ``r`` (``(2r+1) x (2r+1)`` pixels) around each keypoint
from the RGB image and the normal map, concatenates them to 6 channels and resamples the window
to ``112 x 112`` with RoI Align; crops near the border cover fewer pixels.

Pixel convention (graspkit's, :mod:`graspkit.core.camera`): pixel ``(u, v)`` = (column, row),
the centre of the top-left pixel is ``(0, 0)``, pixel ``i`` covers ``[i - 0.5, i + 0.5]``, and the
image covers ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``. The window of keypoint ``(u, v)`` is the
pixels ``[u - r, u + r] x [v - r, v + r]`` inclusive, i.e. the continuous box
``[u - r - 0.5, v - r - 0.5, u + r + 0.5, v + r + 0.5]``.

``torchvision.ops.roi_align(..., aligned=True)`` puts pixel centres at half-integers in box
coordinates (it subtracts 0.5 from the box before sampling at integer = pixel-centre positions),
so a graspkit box is handed to it shifted by ``+0.5``. Each output cell ``(i, j)`` samples the
box at its centre, ``x_j = x1 + (j + 0.5) (x2 - x1) / out_size`` (averaged over
``sampling_ratio^2`` points per cell when the box is larger than the output), with bilinear
interpolation. Consequences pinned by the tests: with ``out_size == 2r + 1`` and integer
keypoints the crop reproduces the window's pixels exactly; output row ``i`` runs along ``+v``
and column ``j`` along ``+u``.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.ops import roi_align

from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import FieldError, ShapeError, format_indices

Border = Literal["clip", "pad"]


def _check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise FieldError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return value


def keypoint_crop_boxes(keypoints: Tensor, *, radius: int, height: int, width: int, border: Border = "clip") -> Tensor:
    """Continuous crop boxes ``(K, 4)`` = ``[u1, v1, u2, v2]`` in graspkit pixel coordinates.

    ``[u - r - 0.5, v - r - 0.5, u + r + 0.5, v + r + 0.5]``; with ``border="clip"`` intersected
    with the image ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``, with ``"pad"`` kept as is.

    Args:
        keypoints: ``(K, 2)`` pixels ``(u, v)``.
        radius: window radius ``r`` in pixels.
        height, width: image size in pixels.
        border: ``"clip"`` or ``"pad"``.
    """
    half = radius + 0.5
    boxes = torch.cat([keypoints - half, keypoints + half], dim=1)
    if border == "clip":
        lo = torch.tensor([-0.5, -0.5, -0.5, -0.5], dtype=boxes.dtype, device=boxes.device)
        hi = torch.tensor(
            [width - 0.5, height - 0.5, width - 0.5, height - 0.5], dtype=boxes.dtype, device=boxes.device
        )
        boxes = torch.minimum(torch.maximum(boxes, lo), hi)
    return boxes


def keypoint_crops(
    maps: Tensor,
    keypoints: Tensor,
    batch_index: Tensor,
    *,
    radius: int,
    out_size: int = 112,
    border: Border = "clip",
    sampling_ratio: int = -1,
) -> Tensor:
    """Crop a ``(2r+1) x (2r+1)`` window around every keypoint and resample it to ``out_size^2``.

    One vectorised ``roi_align`` call for all keypoints of all images; differentiable with
    respect to ``maps``.

    Border behaviour:
        * ``"clip"`` (the paper's): the window is intersected with the image, so a crop near the
          border covers fewer pixels and is stretched to ``out_size`` (its aspect ratio changes).
          Sample points in the outer half pixel of the image take the edge pixel's value
          (roi_align's clamping); no value from outside the image is used.
        * ``"pad"``: the window is kept; the maps are treated as zero outside the image (they are
          zero-padded by ``r + 1`` pixels), so a sample at an outside pixel centre is exactly 0
          and the scale of every crop is the same.

    Args:
        maps: ``(B, C, H, W)`` float maps (e.g. RGB ‖ normals, ``C = 6``).
        keypoints: ``(K, 2)`` pixels ``(u, v)`` inside the image (``-0.5 <= u < W - 0.5``,
            ``-0.5 <= v < H - 0.5``), any real values (bilinear interpolation between pixels).
        batch_index: ``(K,)`` integer index of each keypoint's image in ``maps``.
        radius: window radius ``r >= 0`` in pixels.
        out_size: output side length (112 in the paper).
        border: ``"clip"`` or ``"pad"`` (see above).
        sampling_ratio: roi_align's samples per output cell and axis (``-1``: adaptive,
            ``ceil(box side / out_size)``, which averages — anti-aliases — when downsampling).
    Returns:
        ``(K, C, out_size, out_size)`` crops in ``maps``' dtype; row ``i`` along ``+v``, column
        ``j`` along ``+u``. ``K = 0`` gives an empty batch.
    Raises:
        ShapeError, NonFiniteError, FieldError: bad shapes, non-finite keypoints, keypoints outside
        the image, batch indices out of range, bad ``radius`` / ``out_size`` / ``border``.
    """
    check_shape(maps, (None, None, None), "maps", batch_ndim=1)
    check_shape(keypoints, (2,), "keypoints", batch_ndim=1)
    check_shape(batch_index, (), "batch_index", batch_ndim=1)
    if batch_index.shape[0] != keypoints.shape[0]:
        raise ShapeError(f"batch_index: has {batch_index.shape[0]} entries, keypoints has {keypoints.shape[0]}")
    if not maps.is_floating_point():
        raise FieldError(f"maps: must be a floating tensor, got {maps.dtype}")
    if batch_index.is_floating_point() or batch_index.dtype == torch.bool:
        raise FieldError(f"batch_index: must be an integer tensor, got {batch_index.dtype}")
    radius = _check_int(radius, "radius", 0)
    out_size = _check_int(out_size, "out_size", 1)
    if border not in ("clip", "pad"):
        raise FieldError(f"border: expected 'clip' or 'pad', got {border!r}")
    B, _, H, W = maps.shape
    keypoints = keypoints.to(device=maps.device, dtype=maps.dtype)
    batch_index = batch_index.to(maps.device)
    check_finite(keypoints, "keypoints")
    outside = (keypoints[:, 0] < -0.5) | (keypoints[:, 0] >= W - 0.5)
    outside |= (keypoints[:, 1] < -0.5) | (keypoints[:, 1] >= H - 0.5)
    if bool(outside.any()):
        raise FieldError(f"keypoints: outside the {W}x{H} image at indices {format_indices(outside.cpu().numpy())}")
    bad_index = (batch_index < 0) | (batch_index >= B)
    if bool(bad_index.any()):
        raise FieldError(f"batch_index: not in [0, {B}) at indices {format_indices(bad_index.cpu().numpy())}")

    boxes = keypoint_crop_boxes(keypoints, radius=radius, height=H, width=W, border=border)
    if border == "pad":
        pad = radius + 1  # every sample point then lies inside the padded maps (no clamping)
        maps = F.pad(maps, (pad, pad, pad, pad))
        boxes = boxes + pad
    rois = torch.cat([batch_index.to(maps.dtype)[:, None], boxes + 0.5], dim=1)  # roi_align: centres at +0.5
    return roi_align(maps, rois, output_size=out_size, spatial_scale=1.0, sampling_ratio=sampling_ratio, aligned=True)


def sample_at_pixels(maps: Tensor, keypoints: Tensor, batch_index: Tensor) -> Tensor:
    """Bilinear samples ``(K, C)`` of ``maps (B, C, H, W)`` at pixels ``(u, v)`` (pixel centres at
    integers, as everywhere in graspkit) of image ``batch_index``; differentiable in ``maps``.
    Border pixels are clamped (no zeros from outside the image)."""
    check_shape(maps, (None, None, None), "maps", batch_ndim=1)
    check_shape(keypoints, (2,), "keypoints", batch_ndim=1)
    _, C, H, W = maps.shape
    if keypoints.shape[0] == 0:
        return maps.new_zeros((0, C))
    kp = keypoints.to(device=maps.device, dtype=maps.dtype)
    b = batch_index.to(maps.device).long()
    u = kp[:, 0].clamp(0, W - 1)
    v = kp[:, 1].clamp(0, H - 1)
    u0 = u.floor().long().clamp(max=W - 2) if W > 1 else torch.zeros_like(b)
    v0 = v.floor().long().clamp(max=H - 2) if H > 1 else torch.zeros_like(b)
    u1 = (u0 + 1).clamp(max=W - 1)
    v1 = (v0 + 1).clamp(max=H - 1)
    au = (u - u0.to(u.dtype))[:, None]
    av = (v - v0.to(v.dtype))[:, None]
    top = maps[b, :, v0, u0] * (1 - au) + maps[b, :, v0, u1] * au
    bottom = maps[b, :, v1, u0] * (1 - au) + maps[b, :, v1, u1] * au
    return top * (1 - av) + bottom * av


__all__ = ["keypoint_crop_boxes", "keypoint_crops", "sample_at_pixels"]
