"""The supporting plane seen from the camera: depth of the known table plane at every pixel.

A robot knows its camera's pose ``T_base_from_cam`` and the platform plane ``{x : n . x = h}``
(base frame, ``n`` = ``platform_normal``, unit, ``h`` = ``height`` in metres), so the camera
z-depth at which the viewing ray of a pixel meets that plane is known in closed form. With
``r = K^-1 [u, v, 1]^T`` (camera frame, ``r_z = 1``), ``R, c`` the rotation and centre of the
camera in the base frame, the point ``c + z R r`` lies on the plane for

    ``z = (h - n . c) / (n . R r)``,

the plane's z-depth at ``(u, v)``. It is finite and positive only where the ray goes towards the
plane (``n . R r < 0`` for a camera above it); elsewhere (at or above the horizon) the pixel has
no plane depth: ``valid`` is False there and the depth is set to ``max_depth``.

Every visible point resting on or above the plane lies in front of it along its ray, so its
z-depth is at most the plane's: ``0 < d <= plane_depth``. :class:`~graspkit.components.dense.DenseFieldHead`
uses that bound as its depth parameterisation (``d = plane_depth * ratio``, ``ratio`` in (0, 1]).

Conventions: pixels ``(u, v)`` = (column, row), the centre of the top-left pixel is ``(0, 0)``;
OpenCV camera axes; metres.
"""

from __future__ import annotations

import torch
from torch import Tensor

from graspkit.core.checks import check_shape
from graspkit.core.errors import FieldError

__all__ = ["plane_depth", "plane_depth_map"]


def plane_depth(
    K: Tensor,
    T_base_from_cam: Tensor,
    uv: Tensor,
    *,
    normal: Tensor | None = None,
    height: float = 0.0,
    max_depth: float = 5.0,
    min_cos: float = 1e-3,
) -> tuple[Tensor, Tensor]:
    """Camera z-depth of the plane ``n . x = height`` (base frame) along the rays of pixels ``uv``.

    Args:
        K: ``(B, 3, 3)`` intrinsics.
        T_base_from_cam: ``(B, 4, 4)`` camera pose in the base frame.
        uv: ``(B, N, 2)`` pixels ``(u, v)``.
        normal: ``(B, 3)`` unit plane normals in the base frame (default ``+z``).
        height: the plane's offset along its normal, metres.
        max_depth: depth (m) reported where the ray does not meet the plane in front.
        min_cos: the ray must point towards the plane by more than this (``-n . R r / |r|``),
            else the pixel is invalid (grazing rays give unbounded depths).
    Returns:
        ``(depth (B, N), valid (B, N) bool)``; ``depth`` in ``(0, max_depth]`` metres.
    Raises:
        ShapeError / FieldError: on inconsistent shapes or ``max_depth <= 0``.
    """
    check_shape(K, (3, 3), "K", batch_ndim=1)
    B = K.shape[0]
    check_shape(T_base_from_cam, (4, 4), "T_base_from_cam", batch_ndim=1)
    check_shape(uv, (None, 2), "uv", batch_ndim=1)
    if T_base_from_cam.shape[0] != B or uv.shape[0] != B:
        raise FieldError(f"plane_depth: batch sizes differ (K {B}, T {T_base_from_cam.shape[0]}, uv {uv.shape[0]})")
    if not max_depth > 0:
        raise FieldError(f"max_depth: must be > 0 m, got {max_depth}")
    dtype = uv.dtype if uv.is_floating_point() else torch.float32
    K = K.to(dtype)
    T = T_base_from_cam.to(device=uv.device, dtype=dtype)
    n = torch.tensor([0.0, 0.0, 1.0], dtype=dtype, device=uv.device).expand(B, 3) if normal is None else normal
    n = torch.nn.functional.normalize(n.to(device=uv.device, dtype=dtype), dim=-1)
    fx, fy, cx, cy = K[:, 0, 0, None], K[:, 1, 1, None], K[:, 0, 2, None], K[:, 1, 2, None]
    skew = K[:, 0, 1, None]
    y = (uv[..., 1] - cy) / fy
    x = (uv[..., 0] - cx - skew * y) / fx
    ray = torch.stack((x, y, torch.ones_like(x)), dim=-1)  # (B, N, 3), camera frame, z = 1
    R, c = T[:, :3, :3], T[:, :3, 3]
    n_cam = torch.einsum("bi,bij->bj", n, R)  # R^T n: the normal in the camera frame
    denom = torch.einsum("bnj,bj->bn", ray, n_cam)  # n . R r
    num = height - torch.einsum("bi,bi->b", n, c)[:, None]  # h - n . c  (< 0 above the plane)
    cos = -denom / torch.linalg.vector_norm(ray, dim=-1)
    depth = num / torch.where(denom.abs() > 0, denom, torch.full_like(denom, -1.0))
    valid = (cos > min_cos) & (num < 0) & (depth > 0) & (depth <= max_depth)
    return torch.where(valid, depth, torch.full_like(depth, max_depth)), valid


def plane_depth_map(
    K: Tensor,
    T_base_from_cam: Tensor,
    size: tuple[int, int],
    *,
    stride: int = 1,
    normal: Tensor | None = None,
    height: float = 0.0,
    max_depth: float = 5.0,
) -> tuple[Tensor, Tensor]:
    """:func:`plane_depth` on a pixel grid: ``(depth (B, 1, h, w), valid (B, 1, h, w))``.

    ``size = (H, W)`` is the image size; with ``stride = s`` the grid has ``(ceil(H/s), ceil(W/s))``
    cells, cell ``(i, j)`` at pixel ``(j s, i s)`` (:mod:`graspkit.data.heatmaps`' convention).
    """
    H, W = (int(v) for v in size)
    h, w = -(-H // stride), -(-W // stride)
    dtype = K.dtype if K.is_floating_point() else torch.float32
    vs, us = torch.meshgrid(
        torch.arange(h, dtype=dtype, device=K.device) * stride,
        torch.arange(w, dtype=dtype, device=K.device) * stride,
        indexing="ij",
    )
    uv = torch.stack((us, vs), dim=-1).reshape(1, h * w, 2).expand(K.shape[0], -1, -1)
    depth, valid = plane_depth(K, T_base_from_cam, uv, normal=normal, height=height, max_depth=max_depth)
    return depth.reshape(-1, 1, h, w), valid.reshape(-1, 1, h, w)
