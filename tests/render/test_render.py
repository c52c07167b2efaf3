"""Path-traced images: alignment with the geometry, lighting conventions, background, glass, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.render import EnvironmentLight, SceneStyle, Softbox, TableAppearance, TableGeometry, render, srgb_encode
from graspkit.render.styles import get_style


def test_rgb_silhouette_is_centred_on_the_projection(oblique_camera, uniform_style, rt):
    """A white sphere under a uniform sky on black: the image's intensity centroid is the
    projection of the sphere centre (box filter = pixel-area coverage, so sub-pixel exact)."""
    K, T = oblique_camera
    center = np.array([0.02, 0.01, 0.05])
    result = render([rt.sphere(center, 0.05, rgb=(1, 1, 1))], K, T, uniform_style, table=rt.FAR_TABLE, spp=8)
    weight = result.rgb_linear.sum(axis=-1)
    v, u = np.meshgrid(np.arange(K.height), np.arange(K.width), indexing="ij")
    centroid = np.array([(weight * u).sum(), (weight * v).sum()]) / weight.sum()
    expected = K.project(se3.transform_points(se3.pose_inverse(T), center))
    np.testing.assert_allclose(centroid, expected, atol=0.05)
    # Where the geometry sees nothing (and no neighbour sees anything) the image is background.
    empty = ~np.any([np.roll(result.instance, s, axis=a) >= 0 for a in (0, 1) for s in (-1, 0, 1)], axis=0)
    assert np.all(result.rgb_linear[empty] == 0.0)
    assert np.all(result.rgb_linear[result.instance == 1].sum(axis=-1) > 0.3)


def test_background_colour_is_composited_and_environment_is_hidden(oblique_camera, rt):
    K, T = oblique_camera
    style = SceneStyle(
        name="bg", environment=EnvironmentLight(zenith=(3.0,) * 3, horizon=(3.0,) * 3), background_rgb=(0.2, 0.4, 0.6)
    )
    result = render([rt.sphere((0.02, 0.01, 0.05), 0.05)], K, T, style, table=rt.FAR_TABLE, spp=4)
    empty = ~np.any([np.roll(result.instance, s, axis=a) >= 0 for a in (0, 1) for s in (-1, 0, 1)], axis=0)
    background = np.array([0.2, 0.4, 0.6])
    np.testing.assert_allclose(result.rgb_linear[empty], np.broadcast_to(background, (empty.sum(), 3)), atol=1e-6)
    np.testing.assert_allclose(result.rgb[empty], np.broadcast_to(srgb_encode(background), (empty.sum(), 3)), atol=1e-6)


def test_environment_seen_directly_matches_its_analytic_radiance(rt):
    """Escaping camera rays see EnvironmentLight.radiance(world direction): pins the envmap's
    orientation (zenith = world +z) and azimuth convention (atan2(y, x))."""
    K = CameraIntrinsics(fx=40.0, fy=40.0, cx=31.5, cy=23.5, width=64, height=48)
    T = se3.look_at([0.0, 0.0, 0.0], [1.0, 0.3, 0.6])  # looking up, away from the table
    env = EnvironmentLight(
        zenith=(0.2, 0.3, 0.9),
        horizon=(0.9, 0.5, 0.2),
        softboxes=(Softbox(azimuth_deg=16.7, elevation_deg=31.0, radius_deg=20.0, radiance=(2.0, 2.0, 2.0)),),
        height_px=128,
    )
    style = SceneStyle(name="sky", environment=env)
    result = render([], K, T, style, table=TableGeometry(center_xy=(0.0, -5.0)), spp=4)
    rays_world = K.pixel_rays() @ T[:3, :3].T
    rays_world /= np.linalg.norm(rays_world, axis=-1, keepdims=True)
    expected = env.radiance(rays_world)
    box_angle = np.degrees(np.arccos(np.clip(rays_world @ env.softboxes[0].direction(), -1, 1)))
    # Away from the softbox rim and from the horizon, where sqrt(sin(elevation)) is infinitely
    # steep and the map's bilinear interpolation differs from the analytic value.
    elevation = np.degrees(np.arcsin(rays_world[..., 2]))
    away_from_edge = (np.abs(box_angle - 20.0) > 4.0) & (np.abs(elevation) > 4.0) & (result.instance == -1)
    assert np.sum(away_from_edge & (box_angle < 16.0)) > 100  # the softbox is in view
    np.testing.assert_allclose(result.rgb_linear[away_from_edge], expected[away_from_edge], rtol=0.03, atol=0.01)


def test_sky_lights_the_table_from_above(rt):
    """Light only from the upper hemisphere lights the table top; only from below it does not
    (an environment map turned the wrong way would light both halfway)."""
    K = CameraIntrinsics(fx=40.0, fy=40.0, cx=23.5, cy=17.5, width=48, height=36)
    T = se3.look_at([0.0, -0.2, 0.5], [0.0, 0.0, 0.0])
    table = TableGeometry(size_xy=(2.0, 2.0))
    lit = []
    for sky, ground in (((1.0,) * 3, (0.0,) * 3), ((0.0,) * 3, (1.0,) * 3)):
        env = EnvironmentLight(zenith=sky, horizon=sky, ground=ground)
        style = SceneStyle(name="hemi", environment=env, table=TableAppearance(color_a=(0.5, 0.5, 0.5)))
        lit.append(render([], K, T, style, table=table, spp=4).rgb_linear.mean())
    assert lit[0] > 0.3
    assert lit[1] < 0.01


def test_glass_needs_path_depth_to_transmit(tiny_camera, rt):
    """Glass pixels show what is behind only if paths are long enough to pass through it
    (camera -> glass -> glass -> table -> light): dielectric refraction, not a mask."""
    K, T = tiny_camera
    glass = rt.sphere((0.0, 0.0, 0.05), 0.05, "transparent", rgb=(1, 1, 1), subdivisions=3)
    style = get_style("studio_grey")
    short = render([glass], K, T, style, spp=4, max_depth=2)
    long = render([glass], K, T, style, spp=4, max_depth=10)
    mask = short.instance == 1
    assert mask.sum() > 50
    assert long.rgb_linear[mask].mean() > 4.0 * short.rgb_linear[mask].mean()


def test_render_is_deterministic_per_seed(tiny_camera, rt):
    K, T = tiny_camera
    objects = [rt.sphere((0.0, 0.0, 0.04), 0.04, "reflective", subdivisions=2)]
    style = get_style("checker_lab")
    a = render(objects, K, T, style, spp=2, seed=7)
    b = render(objects, K, T, style, spp=2, seed=7)
    c = render(objects, K, T, style, spp=2, seed=8)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert not np.array_equal(a.rgb, c.rgb)
    np.testing.assert_array_equal(a.depth, c.depth)  # geometry does not depend on the seed
    assert a.rgb.dtype == np.float32 and a.rgb.shape == (K.height, K.width, 3)
    assert a.rgb.min() >= 0.0 and a.rgb.max() <= 1.0


def test_table_texture_holds_linear_reflectance(tiny_camera):
    """A texture of one colour renders like that plain colour (no sRGB decoding of the bitmap)."""
    K, T = tiny_camera
    base = get_style("studio_grey")
    images = []
    for pattern in ("plain", "checker", "stripes"):
        table = TableAppearance(pattern=pattern, color_a=(0.6, 0.3, 0.1), color_b=(0.6, 0.3, 0.1), grain=0.0)
        images.append(render([], K, T, base.model_copy(update={"table": table}), spp=2, seed=1).rgb_linear)
    # Same expectation; the samples differ a little because roughplastic picks its lobe with the
    # texture's mean. sRGB decoding would darken 0.6 to 0.32 (-45 %).
    for image in images[1:]:
        np.testing.assert_allclose(image.mean(axis=(0, 1)), images[0].mean(axis=(0, 1)), rtol=0.02)
        assert np.median(np.abs(image - images[0]) / (images[0] + 1e-3)) < 0.02


@pytest.mark.parametrize("name", ["wood_desk", "sunset_stripes"])
def test_named_styles_render(name, tiny_camera, rt):
    K, T = tiny_camera
    result = render([rt.box((0.0, 0.0, 0.03), (0.05, 0.05, 0.06))], K, T, get_style(name), spp=1)
    assert np.isfinite(result.rgb_linear).all() and result.rgb.mean() > 0.02


@pytest.mark.parametrize("sky", [True, False])
def test_random_styles_render_with_and_without_a_sky(sky, tiny_camera, rt):
    from graspkit.render import random_style

    seed = next(s for s in range(100) if (random_style(np.random.default_rng(s)).environment is not None) == sky)
    style = random_style(np.random.default_rng(seed))
    K, T = tiny_camera
    result = render([rt.box((0.0, 0.0, 0.03), (0.05, 0.05, 0.06))], K, T, style, spp=2)
    assert np.isfinite(result.rgb_linear).all() and result.rgb_linear.mean() > 1e-3  # lit: never all black
    assert (style.environment is None) == (not sky) and (sky or style.point_lights)


def test_srgb_encode():
    x = np.array([-1.0, 0.0, 0.0031308, 0.18, 0.5, 1.0, 2.0])
    y = srgb_encode(x)
    np.testing.assert_allclose(y[[0, 1, 5, 6]], [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(y[2], 12.92 * 0.0031308)
    np.testing.assert_allclose(y[2], 1.055 * 0.0031308 ** (1 / 2.4) - 0.055, atol=1e-6)  # continuous at the knee
    np.testing.assert_allclose(y[3:5], [0.461356, 0.735357], atol=1e-6)
