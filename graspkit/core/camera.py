"""Pinhole camera intrinsics, projection and back-projection (OpenCV convention).

Conventions:
    * Camera frame (OpenCV): +x right, +y down, +z forward (optical axis). Metres.
    * Pixels ``(u, v)``: ``u`` = column (grows with +x), ``v`` = row (grows with +y);
      the centre of the top-left pixel is ``(0, 0)``; continuous coordinates.
    * ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``; no skew, no distortion.
    * "Depth" ``d`` of a point is its camera-frame ``z`` (not the ray length), so
      ``P = d K^-1 [u, v, 1]^T``.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from graspkit.core._array import Array, as_float_array, namespace, to_numpy
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import ShapeError


class CameraIntrinsics(BaseModel):
    """Pinhole intrinsics of an image of ``width x height`` pixels.

    Example:
        >>> cam = CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)
        >>> cam.project(np.array([0.1, 0.0, 1.0]))
        array([210., 120.])
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    fx: float = Field(gt=0, description="focal length along u, pixels")
    fy: float = Field(gt=0, description="focal length along v, pixels")
    cx: float = Field(description="principal point u, pixels")
    cy: float = Field(description="principal point v, pixels")
    width: int = Field(gt=0, description="image width, pixels")
    height: int = Field(gt=0, description="image height, pixels")

    @field_validator("fx", "fy", "cx", "cy")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not np.isfinite(v):
            raise ValueError("must be finite")
        return v

    @classmethod
    def from_K(cls, K: Array, width: int, height: int) -> CameraIntrinsics:
        """Build from a ``3x3`` matrix; rejects skew and a bottom row other than ``[0, 0, 1]``."""
        K = np.asarray(to_numpy(K), dtype=np.float64)
        if K.shape != (3, 3):
            raise ShapeError(f"K: expected shape (3, 3), got {K.shape}")
        if not np.allclose([K[0, 1], K[1, 0], K[2, 0], K[2, 1]], 0.0) or not np.isclose(K[2, 2], 1.0):
            raise ShapeError(f"K: expected [[fx,0,cx],[0,fy,cy],[0,0,1]], got {K.tolist()}")
        return cls(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], width=width, height=height)

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, vertical field of view in degrees."""
        f = 0.5 * height / np.tan(np.deg2rad(fov_y_deg) / 2.0)
        return cls(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height)

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def K_inv(self) -> np.ndarray:
        """``(3, 3)`` float64 inverse, in closed form."""
        return np.array(
            [[1.0 / self.fx, 0.0, -self.cx / self.fx], [0.0, 1.0 / self.fy, -self.cy / self.fy], [0.0, 0.0, 1.0]]
        )

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the image resized by ``factor`` (pixel-centre convention kept)."""
        return CameraIntrinsics(
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            width=round(self.width * factor),
            height=round(self.height * factor),
        )

    def project(self, points: Array) -> Array:
        """Camera-frame points ``(..., 3)`` (metres, ``z > 0``) -> pixels ``(..., 2)``.

        Points with ``z <= 0`` are behind the camera; use :meth:`project_with_depth`
        and check the depth where that can happen.
        """
        uv, _ = self.project_with_depth(points)
        return uv

    def project_with_depth(self, points: Array) -> tuple[Array, Array]:
        """Camera-frame points ``(..., 3)`` -> (pixels ``(..., 2)``, depth ``z`` ``(...)``)."""
        points = as_float_array(points)
        check_shape(points, (3,), "points")
        xp = namespace(points)
        z = points[..., 2]
        u = self.fx * points[..., 0] / z + self.cx
        v = self.fy * points[..., 1] / z + self.cy
        return xp.stack([u, v], axis=-1), z

    def unproject(self, pixels: Array, depth: Array) -> Array:
        """Pixels ``(..., 2)`` and depth ``(...)`` (camera ``z``, metres) -> points ``(..., 3)``:
        ``P = d K^-1 [u, v, 1]^T``."""
        pixels = as_float_array(pixels)
        depth = as_float_array(depth, like=pixels)
        check_shape(pixels, (2,), "pixels")
        if tuple(depth.shape) != tuple(pixels.shape[:-1]):
            raise ShapeError(f"depth: expected shape {tuple(pixels.shape[:-1])}, got {tuple(depth.shape)}")
        check_finite(pixels, "pixels")
        check_finite(depth, "depth")
        xp = namespace(pixels)
        x = (pixels[..., 0] - self.cx) / self.fx * depth
        y = (pixels[..., 1] - self.cy) / self.fy * depth
        return xp.stack([x, y, depth], axis=-1)

    def contains(self, pixels: Array, margin: float = 0.0) -> Array:
        """``(...)`` bool: pixel centres inside the image (``-0.5 <= u < width - 0.5``), shrunk by
        ``margin`` pixels."""
        u, v = pixels[..., 0], pixels[..., 1]
        return (
            (u >= -0.5 + margin)
            & (u < self.width - 0.5 - margin)
            & (v >= -0.5 + margin)
            & (v < self.height - 0.5 - margin)
        )

    def pixel_rays(self) -> np.ndarray:
        """Camera-frame rays through every pixel centre, scaled to ``z = 1``.

        Returns:
            ``(H, W, 3)`` float64 ``K^-1 [u, v, 1]^T = ((u - cx) / fx, (v - cy) / fy, 1)`` at row
            ``v``, column ``u``: the point at depth ``d`` seen by pixel ``(u, v)`` is ``d * ray``
            (not unit vectors; normalise for directions).
        """
        v, u = np.meshgrid(
            np.arange(self.height, dtype=np.float64), np.arange(self.width, dtype=np.float64), indexing="ij"
        )
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)

    def depth_to_points(self, depth: Array) -> Array:
        """Depth image ``(H, W)`` (camera z, metres; 0 = invalid) -> points ``(H, W, 3)``:
        ``depth[..., None] * pixel_rays()``, in ``depth``'s namespace and dtype."""
        depth = as_float_array(depth)
        if tuple(depth.shape) != (self.height, self.width):
            raise ShapeError(f"depth: expected shape ({self.height}, {self.width}), got {tuple(depth.shape)}")
        return as_float_array(self.pixel_rays(), like=depth) * depth[..., None]
