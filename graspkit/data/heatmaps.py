"""Keypoint heatmaps: the one pixel <-> heatmap-cell convention and the Gaussian targets.

Shared by the dataset (:class:`graspkit.data.dataset.GraspSceneDataset` writes the targets) and
the detectors (:mod:`graspkit.components.detectors` predicts, trains on and decodes them), so the
network and its targets agree by construction.

Pixel <-> cell convention:
    Pixels follow OpenCV / :class:`graspkit.core.CameraIntrinsics`: ``(u, v) = (column, row)``,
    the centre of the top-left pixel is ``(0, 0)``, pixel ``u`` covers ``[u - 0.5, u + 0.5)``.
    A heatmap at output stride ``s`` has cell ``(i, j)`` = ``(row, column)`` centred on pixel
    ``(u, v) = (j * s, i * s)`` (:func:`cell_to_pixel`); conversely a pixel has continuous cell
    coordinates ``(u / s, v / s)`` (:func:`pixel_to_cell`, the "``u_cell = u / s``" rule) and its
    *nearest cell* is ``floor(u / s + 0.5)`` (:func:`nearest_cells`). This is where stride-2
    convolutions with "same" padding (kernel ``k``, padding ``(k - 1) / 2``) put their output
    samples, so ResNet-family features, and the aligned upsampling of the detector's neck, agree
    with it exactly. (It is *not* :meth:`CameraIntrinsics.scaled` by ``1 / s``, which describes a
    resized image whose pixels average ``s x s`` blocks; the heatmap's intrinsics are ``K`` with
    ``fx, fy, cx, cy`` divided by ``s``.)

    A ``(H, W)`` image has a ``(ceil(H / s), ceil(W / s))`` heatmap (:func:`heatmap_shape`):
    exactly the cells whose centre pixel lies inside the image. A pixel in the last half-cell at
    the right/bottom border (``u / s + 0.5`` past the last cell) belongs to the last cell.

Targets (CenterNet ``draw_umich_gaussian``, :func:`render_heatmap_targets`):
    each keypoint draws ``exp(-(dx^2 + dy^2) / (2 sigma^2))``, ``dx, dy`` in cells from its nearest
    cell, with ``sigma = (2 r + 1) / 6`` on the ``(2 r + 1) x (2 r + 1)`` window of radius ``r``
    cells (zero outside it), so the target is exactly 1 at the nearest cell; overlapping Gaussians
    are combined with an element-wise max.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from graspkit.core.arrays import Array, as_float_array, namespace
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import ConfigError, FieldError, ShapeError, format_indices

__all__ = [
    "DEFAULT_RADIUS",
    "as_keypoint_mask",
    "cell_to_pixel",
    "check_stride",
    "heatmap_shape",
    "instance_at_cells",
    "nearest_cells",
    "pixel_to_cell",
    "render_heatmap_targets",
]

DEFAULT_RADIUS = 2
"""Default Gaussian window radius ``r`` in cells (``sigma = 5 / 6`` cells)."""


def check_stride(stride: int, name: str = "stride") -> None:
    """Require a positive integer output stride, else :class:`ConfigError` naming ``name``."""
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ConfigError(f"{name}: expected a positive integer, got {stride!r}")


def heatmap_shape(image_size: Sequence[int], stride: int) -> tuple[int, int]:
    """Heatmap size ``(ceil(H / s), ceil(W / s))`` of an ``(H, W)`` image at output stride ``s``.

    Example:
        >>> heatmap_shape((61, 83), 4)
        (16, 21)
    """
    H, W = (int(n) for n in image_size)
    check_stride(stride)
    return -(-H // stride), -(-W // stride)


def pixel_to_cell(uv: Array, stride: int) -> Array:
    """Continuous heatmap-cell coordinates ``(x, y) = (u / s, v / s)`` of pixels.

    Args:
        uv: ``(..., 2)`` pixel coordinates ``(u, v) = (column, row)``, OpenCV pixel centres
            (numpy or torch).
        stride: output stride ``s`` of the heatmap.
    Returns:
        ``(..., 2)`` cell coordinates ``(column, row)``; cell ``(i, j)`` has centre ``(j, i)``.
    """
    check_stride(stride)
    return uv / stride


def cell_to_pixel(cell_xy: Array, stride: int) -> Array:
    """Pixel ``(u, v) = (x * s, y * s)`` of cell coordinates ``(x, y) = (column, row)``.

    Inverse of :func:`pixel_to_cell`; integer cells map to their centre pixel.
    """
    check_stride(stride)
    return cell_xy * stride


def nearest_cells(uv: Array, stride: int, heatmap_size: Sequence[int]) -> tuple[Array, Array]:
    """Nearest heatmap cells of pixels and the sub-cell offsets from their centres.

    Args:
        uv: ``(..., 2)`` pixels ``(u, v)`` (numpy or torch; integers are promoted to float).
        stride: output stride ``s``.
        heatmap_size: ``(h, w)`` cells (:func:`heatmap_shape` of the image).
    Returns:
        ``cells (..., 2)`` int64 ``(column, row) = floor(uv / s + 0.5)``, clipped into the heatmap
        (only the last half-cell at the right/bottom border of an image is clipped), and
        ``offsets (..., 2)`` ``uv / s - cells`` in ``uv``'s float dtype: in ``[-0.5, 0.5)``, or
        ``[0.5, 1)`` in that border half-cell. ``cell_to_pixel(cells + offsets, s) == uv``.

    Example:
        >>> import numpy as np
        >>> cells, offsets = nearest_cells(np.array([[13.0, 6.0]]), 4, (16, 24))
        >>> cells.tolist(), offsets.tolist()
        ([[3, 2]], [[0.25, -0.5]])
    """
    uv = as_float_array(uv)
    check_shape(uv, (2,), "uv")
    xp = namespace(uv)
    h, w = (int(n) for n in heatmap_size)
    cell = pixel_to_cell(uv, stride)
    nearest = xp.floor(cell + 0.5)
    nearest = xp.stack([xp.clip(nearest[..., 0], 0, w - 1), xp.clip(nearest[..., 1], 0, h - 1)], axis=-1)
    return xp.astype(nearest, xp.int64), cell - nearest


def instance_at_cells(instance: torch.Tensor, stride: int) -> torch.Tensor:
    """The instance id of every cell's centre pixel: ``instance[..., ::s, ::s]``.

    Cell ``(i, j)`` is centred on pixel ``(u, v) = (j * s, i * s)`` (module docstring), so this
    samples the id map exactly there; a ``(H, W)`` map gives ``(ceil(H / s), ceil(W / s))`` cells,
    the heatmap's shape. Ids keep their meaning (``-1`` nothing, ``0`` table, ``k`` object ``k - 1``;
    ``> 0`` is "an object"). The detector's objectness target and the dense head's object weights
    both read the instance map through this function.

    Args:
        instance: ``(..., H, W)`` integer instance ids.
        stride: the heatmap's output stride ``s`` in pixels.
    Returns:
        ``(..., ceil(H / s), ceil(W / s))`` ids (a view of ``instance``).
    Raises:
        ConfigError: a bad ``stride``. ShapeError: fewer than 2 dimensions. FieldError: not integers.
    """
    check_stride(stride)
    if instance.ndim < 2:
        raise ShapeError(f"instance: expected shape (..., H, W), got {tuple(instance.shape)}")
    if instance.is_floating_point() or instance.dtype == torch.bool:
        raise FieldError(f"instance: expected integer ids, got dtype {instance.dtype}")
    return instance[..., ::stride, ::stride]


def as_keypoint_mask(mask: Array, shape: tuple[int, ...], name: str) -> torch.Tensor:
    """``mask`` as a bool tensor of exactly ``shape`` (``(B, K)`` keypoint masks; 0/1 accepted).

    Raises:
        ShapeError: another shape. FieldError: values other than booleans or 0/1.
    """
    mask = torch.as_tensor(mask)
    if tuple(mask.shape) != shape:
        raise ShapeError(f"{name}: expected shape {shape}, got {tuple(mask.shape)}")
    if mask.dtype != torch.bool:
        if not bool(((mask == 0) | (mask == 1)).all()):
            raise FieldError(f"{name}: expected booleans (or 0/1), got other values")
        mask = mask != 0
    return mask


def render_heatmap_targets(
    keypoints: torch.Tensor,
    keypoint_mask: torch.Tensor,
    image_size: Sequence[int],
    stride: int,
    *,
    radius: int = DEFAULT_RADIUS,
) -> torch.Tensor:
    """Gaussian keypoint heatmap targets, CenterNet ``draw_umich_gaussian`` style.

    Each valid keypoint draws ``exp(-(dx^2 + dy^2) / (2 sigma^2))`` with ``sigma = (2 r + 1) / 6``
    on the ``(2 r + 1) x (2 r + 1)`` cell window centred on its nearest cell
    (:func:`nearest_cells`; zero outside the window), so the peak is exactly 1 at that cell.
    Overlapping Gaussians are combined with an element-wise max.

    Args:
        keypoints: ``(B, K, 2)`` pixels ``(u, v)``, OpenCV convention (module docstring).
        keypoint_mask: ``(B, K)`` bool, True for real keypoints (padding entries are ignored
            and may hold any value).
        image_size: ``(H, W)`` of the images in pixels.
        stride: heatmap output stride ``s``.
        radius: window half-width ``r`` in cells.
    Returns:
        ``(B, 1, ceil(H / s), ceil(W / s))`` targets in ``[0, 1]``, dtype of ``keypoints``
        (float32 for integer input).
    Raises:
        ShapeError: bad shapes. NonFiniteError: a valid keypoint is NaN/inf.
        FieldError: a valid keypoint outside the image ``[-0.5, W - 0.5) x [-0.5, H - 0.5)``.
        ConfigError: a bad ``stride`` or ``radius``.
    """
    if keypoints.ndim != 3 or keypoints.shape[-1] != 2:
        raise ShapeError(f"keypoints: expected shape (B, K, 2), got {tuple(keypoints.shape)}")
    mask = as_keypoint_mask(keypoint_mask, tuple(keypoints.shape[:2]), "keypoint_mask")
    if isinstance(radius, bool) or not isinstance(radius, int) or radius < 0:
        raise ConfigError(f"radius: expected a non-negative integer, got {radius!r}")
    h, w = heatmap_shape(image_size, stride)
    H, W = (int(n) for n in image_size)
    if not keypoints.is_floating_point():
        keypoints = keypoints.to(torch.float32)
    check_finite(keypoints[mask], "keypoints (where keypoint_mask)")
    limit = torch.tensor([W - 0.5, H - 0.5], dtype=keypoints.dtype, device=keypoints.device)
    outside = ((keypoints < -0.5) | (keypoints >= limit)).any(-1) & mask
    if bool(outside.any()):
        raise FieldError(
            f"keypoints: {int(outside.sum())} valid keypoints lie outside the {H}x{W} image "
            f"at flat (batch * K + k) indices {format_indices(outside.reshape(-1))}"
        )
    dtype, device = keypoints.dtype, keypoints.device
    # Padding entries may be NaN/inf: give them a harmless position (they are masked out below).
    kp = torch.where(mask[..., None], keypoints, torch.zeros((), dtype=dtype, device=device))
    cells, _ = nearest_cells(kp, stride, (h, w))
    cells = cells.to(dtype)
    xs = torch.arange(w, dtype=dtype, device=device)
    ys = torch.arange(h, dtype=dtype, device=device)
    dx = xs[None, None, None, :] - cells[..., 0, None, None]  # (B, K, 1, w)
    dy = ys[None, None, :, None] - cells[..., 1, None, None]  # (B, K, h, 1)
    sigma = (2 * radius + 1) / 6.0
    g = torch.exp(-(dx**2 + dy**2) / (2 * sigma**2))
    inside = (dx.abs() <= radius) & (dy.abs() <= radius) & mask[..., None, None]
    g = torch.where(inside, g, torch.zeros((), dtype=dtype, device=device))
    if g.shape[1] == 0:
        return torch.zeros((keypoints.shape[0], 1, h, w), dtype=dtype, device=device)
    return g.amax(dim=1, keepdim=True)
