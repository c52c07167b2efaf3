"""Simulated depth of an active stereo / time-of-flight camera (the depth-based baselines' input).

:func:`simulate_sensor_depth` turns ground-truth :class:`~graspkit.render.scene.SceneGeometry`
into what a Kinect / RealSense-like sensor returns: metres of camera-frame ``z`` per pixel,
``0`` = invalid (no return). The rules, applied per pixel with the parameters of
:class:`DepthSensorModel` (defaults in brackets):

1. **Glass is seen through or missing.** Where the first hit is a ``transparent`` object the
   sensor measures the surface *behind* it (the scene without transparent objects, ray not
   refracted: a thin-glass approximation), except that the pixel is missing where the glass
   faces the camera within ``transparent_specular_deg`` [10 deg] (the projector's specular
   reflection saturates it) and, randomly, in blobs covering a fraction ``transparent_missing``
   [0.3] of the glass (partial, noisy returns off the glass). Everything below then applies to
   the surface actually measured.
2. **Metal drops out at specular and grazing angles.** With ``theta`` the angle between the
   surface normal and the reversed viewing ray, a ``reflective`` surface is missing with
   probability :func:`metal_dropout_probability`: 1 for ``theta < metal_specular_deg`` [12 deg]
   (mirror reflection of the projector), ``metal_dropout_base`` [0.1] at moderate angles,
   rising smoothly (smoothstep) to 1 between ``metal_grazing_start_deg`` [35] and
   ``metal_grazing_full_deg`` [75] (the pattern is reflected away from the camera). Surviving
   metal pixels get ``metal_noise_scale`` [2] times the axial noise.
3. **Any surface** is missing beyond ``max_incidence_deg`` [80 deg]; outside
   ``[min_range_m, max_range_m]`` [0.15, 3.0 m]; at depth edges (a 4-neighbour differs by more
   than ``edge_jump_m`` [0.02 m] or is invalid) with probability ``edge_dropout`` [0.5]; and at
   random with probability ``random_dropout`` [0.002].
4. **Noise** (Nguyen, Izadi & Lovell, "Modeling Kinect sensor noise for improved 3D
   reconstruction and tracking", 3DIMPVT 2012): lateral noise moves the sampled pixel by a
   Gaussian offset of ``sigma_L(theta) = 0.8 + 0.035 theta / (pi/2 - theta)`` pixels (rounded;
   this also makes edges ragged), and axial noise adds Gaussian noise of
   ``sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2``
   metres (``z`` in metres, ``theta`` in radians; coefficients are parameters).

The random dropouts of rules 1 and 2 are spatially correlated: they threshold a Gaussian random
field smoothed over ``dropout_correlation_px`` [1.5] pixels and mapped to uniform marginals, so a
fraction ``p`` of pixels drops, in blobs. Everything is a deterministic function of ``seed``.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy import ndimage, special

from graspkit.core.arrays import smoothstep
from graspkit.core.errors import ConfigError, ShapeError
from graspkit.render.scene import SceneGeometry


class DepthSensorModel(BaseModel):
    """Parameters of :func:`simulate_sensor_depth` (see the module docstring for the rules).

    Lengths in metres, angles in degrees, probabilities in ``[0, 1]``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    min_range_m: float = Field(default=0.15, ge=0)
    max_range_m: float = Field(default=3.0, gt=0)
    axial_sigma0_m: float = Field(default=0.0012, ge=0)
    axial_sigma_quad_m: float = Field(default=0.0019, ge=0, description="m per m^2 of (z - ref)^2")
    axial_ref_depth_m: float = Field(default=0.4, ge=0)
    axial_angle_coeff_m: float = Field(default=0.0001, ge=0)
    lateral_sigma0_px: float = Field(default=0.8, ge=0)
    lateral_angle_coeff_px: float = Field(default=0.035, ge=0)
    max_incidence_deg: float = Field(default=80.0, gt=0, lt=90)
    random_dropout: float = Field(default=0.002, ge=0, le=1)
    edge_jump_m: float = Field(default=0.02, gt=0)
    edge_dropout: float = Field(default=0.5, ge=0, le=1)
    dropout_correlation_px: float = Field(default=1.5, ge=0)
    transparent_missing: float = Field(default=0.3, ge=0, le=1)
    transparent_specular_deg: float = Field(default=10.0, ge=0, lt=90)
    metal_specular_deg: float = Field(default=12.0, ge=0, lt=90)
    metal_dropout_base: float = Field(default=0.1, ge=0, le=1)
    metal_grazing_start_deg: float = Field(default=35.0, ge=0, le=90)
    metal_grazing_full_deg: float = Field(default=75.0, ge=0, le=90)
    metal_noise_scale: float = Field(default=2.0, ge=0)

    @model_validator(mode="after")
    def _ordered(self) -> DepthSensorModel:
        if self.min_range_m >= self.max_range_m:
            raise ValueError(f"min_range_m ({self.min_range_m}) must be below max_range_m ({self.max_range_m})")
        if self.metal_grazing_start_deg >= self.metal_grazing_full_deg:
            raise ValueError("metal_grazing_start_deg must be below metal_grazing_full_deg")
        return self

    def axial_sigma(self, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Axial noise standard deviation (metres) at depth ``z`` (metres, > 0) and incidence
        ``theta`` (radians, ``< pi/2``), element-wise."""
        z = np.asarray(z, dtype=np.float64)
        theta = np.minimum(np.asarray(theta, dtype=np.float64), np.pi / 2 - 1e-6)
        grazing = theta**2 / (np.pi / 2 - theta) ** 2
        root_z = np.sqrt(np.maximum(z, 1e-6))
        return (
            self.axial_sigma0_m
            + self.axial_sigma_quad_m * (z - self.axial_ref_depth_m) ** 2
            + self.axial_angle_coeff_m / root_z * grazing
        )

    def lateral_sigma_px(self, theta: np.ndarray) -> np.ndarray:
        """Lateral noise standard deviation (pixels) at incidence ``theta`` (radians, ``< pi/2``)."""
        theta = np.minimum(np.asarray(theta, dtype=np.float64), np.pi / 2 - 1e-6)
        return self.lateral_sigma0_px + self.lateral_angle_coeff_px * theta / (np.pi / 2 - theta)


def metal_dropout_probability(theta: np.ndarray, model: DepthSensorModel | None = None) -> np.ndarray:
    """Probability that a metal surface seen at incidence ``theta`` (radians) returns nothing.

    ``1`` below ``metal_specular_deg``; else
    ``base + (1 - base) smoothstep((theta - start) / (full - start))`` with the model's
    ``metal_dropout_base``, ``metal_grazing_start_deg`` and ``metal_grazing_full_deg``.
    """
    m = DepthSensorModel() if model is None else model
    theta = np.asarray(theta, dtype=np.float64)
    start, full = np.deg2rad(m.metal_grazing_start_deg), np.deg2rad(m.metal_grazing_full_deg)
    p = m.metal_dropout_base + (1.0 - m.metal_dropout_base) * smoothstep((theta - start) / (full - start))
    return np.where(theta < np.deg2rad(m.metal_specular_deg), 1.0, p)


def correlated_uniform(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float) -> np.ndarray:
    """``shape`` float64 field with uniform ``[0, 1]`` marginals, correlated over ``sigma_px``
    pixels: white Gaussian noise smoothed by a Gaussian (periodic boundary, so the field is
    stationary), rescaled to unit variance, mapped through the normal CDF."""
    g = rng.standard_normal(shape)
    if sigma_px > 0:
        g = ndimage.gaussian_filter(g, sigma_px, mode="wrap")
        delta = np.zeros(shape)
        delta[0, 0] = 1.0
        g = g / np.sqrt(np.sum(ndimage.gaussian_filter(delta, sigma_px, mode="wrap") ** 2))
    return special.ndtr(g)


def _incidence(normals: np.ndarray, rays: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(-np.sum(normals.astype(np.float64) * rays, axis=-1), 0.0, 1.0))


def _depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    valid = depth > 0
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        a = np.take(depth, np.arange(depth.shape[axis] - 1), axis=axis)
        b = np.take(depth, np.arange(1, depth.shape[axis]), axis=axis)
        va = np.take(valid, np.arange(depth.shape[axis] - 1), axis=axis)
        vb = np.take(valid, np.arange(1, depth.shape[axis]), axis=axis)
        e = (va != vb) | (va & vb & (np.abs(a - b) > jump))
        pad_before = [(0, 0), (0, 0)]
        pad_after = [(0, 0), (0, 0)]
        pad_before[axis], pad_after[axis] = (1, 0), (0, 1)
        edge |= np.pad(e, pad_before) | np.pad(e, pad_after)
    return edge & valid


def simulate_sensor_depth(
    geometry: SceneGeometry, model: DepthSensorModel | None = None, *, seed: int = 0
) -> np.ndarray:
    """Depth image a structured-light / ToF sensor would return for ``geometry``.

    Args:
        geometry: ground truth from :func:`~graspkit.render.mitsuba_renderer.render_geometry`
            or :func:`~graspkit.render.mitsuba_renderer.render` (a ``RenderResult`` is one).
        model: sensor parameters (default :class:`DepthSensorModel()`).
        seed: seed of all randomness (``numpy.random.default_rng(seed)``).

    Returns:
        ``(H, W)`` float32 camera-frame ``z`` in metres; ``0`` = no return.

    Raises:
        ConfigError: ``geometry`` is not a :class:`SceneGeometry`, or a bad seed.
        ShapeError: the geometry's arrays disagree with its intrinsics.
    """
    if not isinstance(geometry, SceneGeometry):
        raise ConfigError(f"geometry: expected a SceneGeometry or RenderResult, got {type(geometry).__name__}")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed: expected an integer >= 0, got {seed!r}")
    m = DepthSensorModel() if model is None else model
    K = geometry.intrinsics
    H, W = K.height, K.width
    for name, arr in (("depth", geometry.depth), ("see_through.depth", geometry.see_through.depth)):
        if np.shape(arr) != (H, W):
            raise ShapeError(f"geometry.{name}: expected shape ({H}, {W}) from the intrinsics, got {np.shape(arr)}")
    rng = np.random.default_rng(seed)
    rays = K.pixel_rays()
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)  # unit viewing directions

    # 1. Glass: measure what lies behind it.
    glass = geometry.material_of_instance(geometry.instance) == "transparent"
    behind = geometry.see_through
    depth = np.where(glass, behind.depth, geometry.depth).astype(np.float64)
    normals = np.where(glass[..., None], behind.normals, geometry.normals)
    material = geometry.material_of_instance(np.where(glass, behind.instance, geometry.instance))
    valid = depth > 0
    theta = np.where(valid, _incidence(normals, rays), 0.0)
    theta_glass = _incidence(geometry.normals, rays)

    # Random fields, always drawn in this order so that results depend only on the seed.
    u_glass = correlated_uniform(rng, (H, W), m.dropout_correlation_px)
    u_metal = correlated_uniform(rng, (H, W), m.dropout_correlation_px)
    u_edge, u_random = rng.random((H, W)), rng.random((H, W))
    offsets = rng.standard_normal((2, H, W))
    axial = rng.standard_normal((H, W))

    drop = glass & ((u_glass < m.transparent_missing) | (theta_glass < np.deg2rad(m.transparent_specular_deg)))
    metal = material == "reflective"
    drop |= metal & (u_metal < metal_dropout_probability(theta, m))
    drop |= theta > np.deg2rad(m.max_incidence_deg)
    drop |= _depth_edges(depth, m.edge_jump_m) & (u_edge < m.edge_dropout)
    drop |= u_random < m.random_dropout
    returned = valid & ~drop

    # 4. Lateral noise (resample a nearby pixel), then axial noise on what was sampled.
    sigma_l = m.lateral_sigma_px(theta)
    rows = np.clip(np.rint(np.arange(H)[:, None] + sigma_l * offsets[0]), 0, H - 1).astype(np.int64)
    cols = np.clip(np.rint(np.arange(W)[None, :] + sigma_l * offsets[1]), 0, W - 1).astype(np.int64)
    z, ok, th = depth[rows, cols], returned[rows, cols], theta[rows, cols]
    sigma_z = m.axial_sigma(z, th) * np.where(metal[rows, cols], m.metal_noise_scale, 1.0)
    z = z + sigma_z * axial
    ok &= (z >= m.min_range_m) & (z <= m.max_range_m)
    return np.where(ok, z, 0.0).astype(np.float32)
