"""Simulated depth sensor: glass seen through, metal dropouts, the noise model, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import ndimage

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError
from graspkit.render import DepthSensorModel, TableGeometry, metal_dropout_probability, render_geometry
from graspkit.render import simulate_sensor_depth as sense
from graspkit.render.sensor import correlated_uniform


@pytest.fixture(scope="module")
def glass_and_diffuse():
    """A diffuse box and a glass box of the same size side by side on the table."""
    import trimesh

    K = CameraIntrinsics(fx=100.0, fy=100.0, cx=32.0, cy=24.0, width=64, height=48)
    T = se3.look_at([0.0, -0.3, 0.55], [0.0, 0.0, 0.0])
    from graspkit.render import RenderObject

    def at(x):
        return se3.pose_from_rotmat_translation(np.eye(3), np.array([x, 0.0, 0.04]))

    objects = [
        RenderObject(trimesh.creation.box((0.08, 0.08, 0.08)), at(-0.07), "normal"),
        RenderObject(trimesh.creation.box((0.08, 0.08, 0.08)), at(0.07), "transparent"),
    ]
    return render_geometry(objects, K, T)


def _interior(mask: np.ndarray, pixels: int = 2) -> np.ndarray:
    return ndimage.binary_erosion(mask, iterations=pixels)


def test_glass_is_seen_through_and_diffuse_agrees_within_noise(glass_and_diffuse):
    geom = glass_and_diffuse
    model = DepthSensorModel()
    depth = sense(geom, model, seed=1)
    diffuse, glass = _interior(geom.instance == 1), _interior(geom.instance == 2)
    assert diffuse.sum() > 100 and glass.sum() > 100

    # Diffuse: nearly every pixel returns, within axial noise (4 sigma) of the true depth of a
    # pixel at most 2 px away (lateral noise), without bias.
    got = depth[diffuse] > 0
    assert got.mean() > 0.95
    measured, true = depth[diffuse][got], geom.depth[diffuse][got]
    four_sigma = 4 * model.axial_sigma(true, np.pi / 3)
    low, high = ndimage.minimum_filter(geom.depth, 5)[diffuse][got], ndimage.maximum_filter(geom.depth, 5)[diffuse][got]
    assert np.mean((measured > low - four_sigma) & (measured < high + four_sigma)) > 0.99
    assert abs(np.median(measured - true)) < 0.001

    # Glass: no pixel returns the glass surface; returns are the table behind it (farther by
    # about the box's height), the rest is missing (0).
    returned = depth[glass] > 0
    assert 0.2 < returned.mean() < 0.95
    behind = geom.see_through.depth[glass][returned]
    assert np.all(np.abs(depth[glass][returned] - behind) < 0.02)
    assert np.all(depth[glass][returned] > geom.depth[glass][returned] + 0.03)


def test_glass_rule_without_random_missing_returns_exactly_what_is_behind(glass_and_diffuse, rt):
    geom = glass_and_diffuse
    noiseless = DepthSensorModel(
        axial_sigma0_m=0.0,
        axial_sigma_quad_m=0.0,
        axial_angle_coeff_m=0.0,
        lateral_sigma0_px=0.0,
        lateral_angle_coeff_px=0.0,
        random_dropout=0.0,
        edge_dropout=0.0,
        transparent_missing=0.0,
        transparent_specular_deg=0.0,
    )
    depth = sense(geom, noiseless, seed=0)
    glass = geom.instance == 2
    np.testing.assert_array_equal(depth[glass], geom.see_through.depth[glass])
    rays = geom.intrinsics.pixel_rays()
    cos_incidence = -np.sum(geom.normals * rays, axis=-1) / np.linalg.norm(rays, axis=-1)
    opaque = (geom.instance >= 0) & ~glass
    frontal = cos_incidence > np.cos(np.deg2rad(noiseless.max_incidence_deg))
    assert np.sum(opaque & ~frontal) > 10  # the diffuse box's side face, seen at 87 degrees
    np.testing.assert_array_equal(depth[opaque & frontal], geom.depth[opaque & frontal])
    assert np.all(depth[opaque & ~frontal] == 0.0)
    # Glass missing everywhere with transparent_missing = 1.
    assert np.all(sense(geom, noiseless.model_copy(update={"transparent_missing": 1.0}))[glass] == 0.0)


def test_metal_dropout_increases_at_grazing_angles(rt):
    K = CameraIntrinsics(fx=110.0, fy=110.0, cx=32.0, cy=24.0, width=64, height=48)
    T = se3.look_at([0.0, -0.45, 0.45], [0.0, 0.0, 0.06])
    geom = render_geometry([rt.sphere((0.0, 0.0, 0.06), 0.06, "reflective")], K, T, table=TableGeometry())
    rays = K.pixel_rays()
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    theta = np.degrees(np.arccos(np.clip(-np.sum(geom.normals * rays, axis=-1), 0, 1)))
    metal = geom.instance == 1
    moderate, grazing = metal & (theta > 15) & (theta < 35), metal & (theta > 62) & (theta < 80)
    assert moderate.sum() > 60 and grazing.sum() > 60
    dropped = np.mean([sense(geom, seed=s) == 0 for s in range(4)], axis=0)
    assert dropped[grazing].mean() > dropped[moderate].mean() + 0.4
    assert dropped[moderate].mean() < 0.3
    # Specular highlight of the projector: always lost (unless lateral noise borrows a neighbour).
    no_lateral = DepthSensorModel(lateral_sigma0_px=0.0, lateral_angle_coeff_px=0.0)
    specular = metal & (theta < 10)
    assert specular.sum() >= 4
    assert np.all(sense(geom, no_lateral)[specular] == 0.0)


def test_metal_dropout_probability_rule():
    m = DepthSensorModel()
    deg = np.deg2rad
    np.testing.assert_allclose(metal_dropout_probability(deg(np.array([0.0, 11.9])), m), 1.0)
    np.testing.assert_allclose(metal_dropout_probability(deg(np.array([12.1, 20.0, 35.0])), m), m.metal_dropout_base)
    np.testing.assert_allclose(metal_dropout_probability(deg(np.array([75.0, 89.0])), m), 1.0)
    np.testing.assert_allclose(metal_dropout_probability(deg(55.0), m), 0.1 + 0.9 * 0.5)  # smoothstep(1/2) = 1/2
    p = metal_dropout_probability(deg(np.linspace(12.5, 90.0, 50)), m)
    assert np.all(np.diff(p) >= 0)


def test_axial_noise_on_a_frontal_plane_has_the_model_sigma():
    """Camera 0.8 m straight above the table: residual std = 0.0012 + 0.0019 (0.8 - 0.4)^2 m."""
    K = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)
    T = se3.look_at([0.0, 0.0, 0.8], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0))
    geom = render_geometry([], K, T, table=TableGeometry(size_xy=(2.0, 2.0)))
    np.testing.assert_allclose(geom.depth, 0.8, rtol=1e-6)
    depth = sense(geom, seed=3)
    got = depth > 0
    assert got.mean() > 0.99  # only the random dropout (0.2 %)
    assert np.std(depth[got] - 0.8) == pytest.approx(0.0012 + 0.0019 * 0.4**2, rel=0.05)
    assert np.abs(np.mean(depth[got] - 0.8)) < 1e-4


def test_range_limits_and_nothing_hit(glass_and_diffuse):
    geom = glass_and_diffuse
    assert np.all(sense(geom, DepthSensorModel(max_range_m=0.3)) == 0.0)
    assert np.all(sense(geom)[geom.instance == -1] == 0.0)


def test_deterministic_per_seed(glass_and_diffuse):
    a, b, c = sense(glass_and_diffuse, seed=5), sense(glass_and_diffuse, seed=5), sense(glass_and_diffuse, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32 and a.shape == glass_and_diffuse.depth.shape


def test_correlated_uniform_field_has_uniform_marginals_and_blobs():
    field = correlated_uniform(np.random.default_rng(0), (128, 128), 1.5)
    assert field.min() >= 0.0 and field.max() <= 1.0
    assert np.mean(field < 0.3) == pytest.approx(0.3, abs=0.04)
    assert np.mean(field) == pytest.approx(0.5, abs=0.03)
    neighbour_corr = np.corrcoef(field[:, :-1].ravel(), field[:, 1:].ravel())[0, 1]
    assert neighbour_corr > 0.7  # correlated over ~1.5 px
    white = correlated_uniform(np.random.default_rng(0), (128, 128), 0.0)
    assert abs(np.corrcoef(white[:, :-1].ravel(), white[:, 1:].ravel())[0, 1]) < 0.05


def test_bad_inputs_raise_typed_errors(glass_and_diffuse):
    with pytest.raises(ConfigError, match="geometry"):
        sense(glass_and_diffuse.depth)
    with pytest.raises(ConfigError, match="seed"):
        sense(glass_and_diffuse, seed=-1)
    with pytest.raises(ValidationError):
        DepthSensorModel(min_range_m=2.0, max_range_m=1.0)
    with pytest.raises(ValidationError):
        DepthSensorModel(transparent_missing=1.5)
