"""Pinhole camera intrinsics, projection and back-projection (OpenCV convention).

Conventions:
    * Camera frame (OpenCV): +x right, +y down, +z forward (optical axis). Metres.
    * Pixels ``(u, v)``: ``u`` = column (grows with +x), ``v`` = row (grows with +y);
      the centre of the top-left pixel is ``(0, 0)``; continuous coordinates.
    * ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``; no skew, no distortion.
    * "Depth" ``d`` of a point is its camera-frame ``z`` (not the ray length), so
      ``P = d K^-1 [u, v, 1]^T``.
    * A usable camera has finite parameters, fields of view ``2 atan(W / 2 fx)`` and
      ``2 atan(H / 2 fy)`` inside ``(MIN_FOV_DEG, MAX_FOV_DEG)`` and its principal point inside the
      image (``-0.5 <= cx <= W - 0.5``, same for ``cy``); anything else is a
      :class:`~graspkit.core.errors.CameraModelError` (a 180-degree "camera" would decode
      translations of 1e15 m).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from graspkit.core.arrays import Array, as_float_array, namespace, to_numpy
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import CameraModelError, InputTypeError, ShapeError, format_indices

MIN_FOV_DEG = 0.1
"""Smallest field of view (degrees, either axis) of a usable camera."""
MAX_FOV_DEG = 175.0
"""Largest field of view (degrees, either axis) of a usable pinhole camera."""


def _real_number(v: Any, name: str) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"{name}: expected a real number, got {type(v).__name__} {v!r}")
    return float(v)


def _whole_number(v: Any, name: str) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise InputTypeError(f"{name}: expected an int (pixels), got {type(v).__name__} {v!r}")
    return int(v)


class CameraIntrinsics(BaseModel):
    """Pinhole intrinsics of an image of ``width x height`` pixels.

    Example:
        >>> cam = CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)
        >>> cam.project(np.array([0.1, 0.0, 1.0]))
        array([210., 120.])
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as e:
            errors = e.errors()
            causes = [err.get("ctx", {}).get("error") for err in errors]
            problems = "; ".join(
                str(c)
                if isinstance(c, InputTypeError)
                else "".join(f"{p}." for p in err["loc"]).rstrip(".")
                + ": " * bool(err["loc"])
                + err["msg"].removeprefix("Value error, ")
                for err, c in zip(errors, causes, strict=True)
            )
            kind = InputTypeError if any(isinstance(c, InputTypeError) for c in causes) else CameraModelError
            raise kind(f"CameraIntrinsics: {problems}") from None

    fx: float = Field(gt=0, description="focal length along u, pixels")
    fy: float = Field(gt=0, description="focal length along v, pixels")
    cx: float = Field(description="principal point u, pixels")
    cy: float = Field(description="principal point v, pixels")
    width: int = Field(gt=0, description="image width, pixels")
    height: int = Field(gt=0, description="image height, pixels")

    @field_validator("fx", "fy", "cx", "cy", mode="before")
    @classmethod
    def _real(cls, v: Any, info: Any) -> Any:
        return _real_number(v, info.field_name)

    @field_validator("width", "height", mode="before")
    @classmethod
    def _whole(cls, v: Any, info: Any) -> Any:
        return _whole_number(v, info.field_name)

    @field_validator("fx", "fy", "cx", "cy")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not np.isfinite(v):
            raise ValueError("must be finite")
        return v

    @model_validator(mode="after")
    def _usable(self) -> CameraIntrinsics:
        for f, size, axis in ((self.fx, self.width, "x"), (self.fy, self.height, "y")):
            fov = math.degrees(2.0 * math.atan(size / (2.0 * f)))
            if not MIN_FOV_DEG < fov < MAX_FOV_DEG:
                raise ValueError(
                    f"f{axis}={f:g} px gives a {fov:.4g} degree field of view over {size} px; a usable pinhole "
                    f"camera has ({MIN_FOV_DEG:g}, {MAX_FOV_DEG:g}) degrees"
                )
        for c, size, name in ((self.cx, self.width, "cx"), (self.cy, self.height, "cy")):
            if not -0.5 <= c <= size - 0.5:
                raise ValueError(f"{name}={c:g} px: the principal point must lie in the image [-0.5, {size - 0.5:g}]")
        return self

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
        """Square pixels, principal point at the image centre, vertical field of view in degrees
        (finite, in ``(MIN_FOV_DEG, MAX_FOV_DEG)``)."""
        fov = _real_number(fov_y_deg, "fov_y_deg")
        if not (math.isfinite(fov) and MIN_FOV_DEG < fov < MAX_FOV_DEG):
            raise CameraModelError(
                f"fov_y_deg: expected a finite angle in ({MIN_FOV_DEG:g}, {MAX_FOV_DEG:g}), got {fov!r}"
            )
        height = _whole_number(height, "height")
        f = 0.5 * height / np.tan(np.deg2rad(fov) / 2.0)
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

    def resized(self, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics of the image resized to ``width x height`` (each axis scaled by its own factor,
        pixel-centre convention kept: ``fx' = fx sx``, ``cx' = (cx + 0.5) sx - 0.5``, ``sx = width / W``)."""
        width, height = _whole_number(width, "width"), _whole_number(height, "height")
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            width=width,
            height=height,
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

        Raises:
            CameraModelError: a point with ``z <= 0`` (behind the camera, or in its plane: its
                projection would land on a mirrored pixel). Use :meth:`project_with_depth` and
                check the depth where such points can occur.
        """
        points = as_float_array(points, name="points")
        check_shape(points, (3,), "points")
        behind = ~(to_numpy(points[..., 2]) > 0)  # NaN counts as behind
        if behind.any():
            raise CameraModelError(
                f"points: {int(behind.sum())} point(s) at z <= 0 (behind the camera) at indices "
                f"{format_indices(behind.reshape(-1))}; project_with_depth returns their depth"
            )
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
