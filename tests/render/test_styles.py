"""Scene styles: named splits, procedural textures and environment maps, validation."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from graspkit.core.errors import ConfigError
from graspkit.render import (
    RANDOM_STYLE_PROBABILITIES,
    RANDOM_STYLE_RANGES,
    STYLES,
    EnvironmentLight,
    SceneStyle,
    Softbox,
    TableAppearance,
    get_style,
    random_style,
    style_names,
)
from graspkit.render.styles import ENVMAP_TO_WORLD, envmap_directions


def test_named_styles_split_into_seen_and_unseen():
    seen, unseen = style_names("seen"), style_names("unseen")
    assert len(seen) == 4 and len(unseen) == 2
    assert set(seen) | set(unseen) == set(STYLES) and not set(seen) & set(unseen)
    assert style_names() == tuple(STYLES)
    for name in STYLES:
        style = get_style(name)
        assert style.name == name and style.description
        assert (style.split == "seen") == (name in seen)
    # Unseen styles differ from every seen one in table pattern/colour and lighting.
    for u in unseen:
        for s in seen:
            assert get_style(u).table != get_style(s).table
            assert get_style(u).environment != get_style(s).environment


def test_unknown_style_and_split_raise():
    with pytest.raises(ConfigError, match="studio_grey"):
        get_style("no_such_style")
    with pytest.raises(ConfigError, match="split"):
        style_names("train")


def test_checker_texture_and_filter():
    app = TableAppearance(pattern="checker", color_a=(0.9, 0.9, 0.9), color_b=(0.1, 0.2, 0.3))
    img = app.texture_image()
    assert img.shape == (2, 2, 3) and img.dtype == np.float32
    np.testing.assert_allclose(img[0, 0], img[1, 1])
    np.testing.assert_allclose(img[0, 1], [0.1, 0.2, 0.3])
    assert app.texture_filter() == "nearest"
    assert TableAppearance(color_a=(0.3, 0.2, 0.1)).texture_image().shape == (1, 1, 3)


def test_stripes_texture_tiles_seamlessly_and_stays_between_its_colours():
    app = TableAppearance(pattern="stripes", color_a=(0.8, 0.6, 0.4), color_b=(0.2, 0.1, 0.05), texture_resolution=128)
    img = app.texture_image()
    assert img.shape == (128, 128, 3)
    lo, hi = np.minimum(app.color_a, app.color_b), np.maximum(app.color_a, app.color_b)
    assert np.all(img >= lo - 1e-6) and np.all(img <= hi + 1e-6)
    # Across the tile's seam the image changes like between interior neighbours (a pattern that
    # is not periodic on the tile jumps by a good part of its colour range there).
    for axis in (0, 1):
        inner = np.abs(np.diff(img, axis=axis)).mean()
        seam = np.abs(np.take(img, 0, axis=axis) - np.take(img, -1, axis=axis)).mean()
        assert seam <= 1.5 * inner
    broken = app.model_copy(update={"texture_resolution": 127}).texture_image()[:, :100]  # cut mid-tile
    assert np.abs(broken[:, 0] - broken[:, -1]).mean() > 3 * np.abs(np.diff(broken, axis=1)).mean()
    np.testing.assert_array_equal(img, app.texture_image())  # deterministic for the seed
    assert not np.array_equal(img, app.model_copy(update={"texture_seed": 1}).texture_image())


def test_envmap_layout_and_radiance():
    d = envmap_directions(32, 64)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert d[0, :, 2].min() > 0.99 and d[-1, :, 2].max() < -0.99  # row 0 = zenith
    np.testing.assert_allclose(ENVMAP_TO_WORLD[:3, :3] @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    env = EnvironmentLight(
        zenith=(1.0, 0.0, 0.0),
        horizon=(0.0, 1.0, 0.0),
        ground=(0.0, 0.0, 1.0),
        softboxes=(Softbox(azimuth_deg=90.0, elevation_deg=0.0, radius_deg=10.0, radiance=(5.0, 5.0, 5.0)),),
        scale=2.0,
    )
    np.testing.assert_allclose(env.radiance(np.array([0.0, 0.0, 1.0])), [2.0, 0.0, 0.0])
    np.testing.assert_allclose(env.radiance(np.array([0.0, 0.0, -1.0])), [0.0, 0.0, 2.0])
    np.testing.assert_allclose(env.radiance(np.array([1.0, 0.0, 0.0])), [0.0, 2.0, 0.0])
    np.testing.assert_allclose(env.radiance(np.array([0.0, 1.0, 0.0])), [10.0, 12.0, 10.0])  # softbox at +y
    elevation_30 = np.array([np.cos(np.pi / 6), 0.0, 0.5])
    np.testing.assert_allclose(env.radiance(elevation_30), 2.0 * np.array([np.sqrt(0.5), 1 - np.sqrt(0.5), 0.0]))
    np.testing.assert_allclose(env.image(), env.radiance(envmap_directions(64, 128)).astype(np.float32))


def test_style_validation():
    with pytest.raises(ValidationError, match="light"):
        SceneStyle(name="dark", environment=None)
    with pytest.raises(ValidationError):
        SceneStyle(name="bg", background_rgb=(1.5, 0.0, 0.0))
    with pytest.raises(ValidationError):
        TableAppearance(pattern="marble")
    with pytest.raises(ValidationError):
        EnvironmentLight(zenith=(-1.0, 0.0, 0.0))
    with pytest.raises(ValidationError):
        SceneStyle(name="x", unknown_field=1)


# ----------------------------------------------------------------------------- random styles
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_style_is_valid_reproducible_and_within_its_documented_ranges(seed):
    R = RANDOM_STYLE_RANGES
    style = random_style(np.random.default_rng(seed), name="r")
    assert style == random_style(np.random.default_rng(seed), name="r")  # the generator state decides
    assert style.name == "r" and style.split == "seen"
    SceneStyle.model_validate(style.model_dump())  # every field passes the model's own validation

    def within(value, key):
        lo, hi = R[key]
        assert lo - 1e-12 <= value <= hi + 1e-12, (key, value)

    t = style.table
    within(t.roughness, "table_roughness")
    within(t.wobble, "wobble")
    within(t.grain, "grain")
    within(t.stripes_per_period, "stripes_per_period")
    within(t.period_m, "checker_period_m" if t.pattern == "checker" else "stripes_period_m")
    for color in (t.color_a, t.color_b):
        _, s, v = colorsys.rgb_to_hsv(*color)
        within(s, "table_saturation")
        within(v, "table_value")
    within(style.exposure, "exposure")
    sat_light = R["light_saturation"][1]
    env = style.environment
    if env is None:
        assert len(style.point_lights) >= 1 and style.background_rgb is not None
    else:
        horizon = max(env.horizon)
        within(horizon, "sky_level")
        assert 0.6 * horizon - 1e-9 <= max(env.zenith) <= 1.2 * horizon + 1e-9
        within(max(env.ground) / horizon, "ground_fraction")
        for c in (env.zenith, env.horizon, env.ground):
            assert colorsys.rgb_to_hsv(*(x / max(c) for x in c))[1] <= R["sky_tint"][1] + 1e-9
        within(len(env.softboxes), "softbox_count")
        for box in env.softboxes:
            within(box.radius_deg, "softbox_radius_deg")
            within(box.elevation_deg, "softbox_elevation_deg")
            # power = peak channel radiance x the disc's solid angle 2 pi (1 - cos r)
            power = max(box.radiance) * 2.0 * np.pi * (1.0 - np.cos(np.deg2rad(box.radius_deg)))
            within(power, "softbox_power")
            assert colorsys.rgb_to_hsv(*(x / max(box.radiance) for x in box.radiance))[1] <= sat_light + 1e-9
    if env is not None:
        within(len(style.point_lights), "point_light_count")
    for light in style.point_lights:
        x, y, z = light.position
        within(float(np.hypot(x, y)), "point_light_radius_m")
        within(z, "point_light_height_m")
        within(max(light.intensity), "point_light_intensity")
    if style.background_rgb is not None:
        _, s, v = colorsys.rgb_to_hsv(*style.background_rgb)
        within(v, "background_value")
        assert s <= 0.3 + 1e-9


def test_random_style_rates_match_the_documented_probabilities():
    P = RANDOM_STYLE_PROBABILITIES
    rng = np.random.default_rng(0)
    styles = [random_style(rng) for _ in range(600)]
    n = len(styles)
    patterns = [s.table.pattern for s in styles]
    for pattern in ("plain", "checker", "stripes"):
        p = P[pattern]
        assert abs(patterns.count(pattern) / n - p) < 4 * np.sqrt(p * (1 - p) / n), pattern  # 4 sigma
    sky = np.array([s.environment is not None for s in styles])
    assert abs(sky.mean() - P["sky"]) < 4 * np.sqrt(P["sky"] * (1 - P["sky"]) / n)
    seen_sky = np.array([s.background_rgb is None for s in styles])[sky]
    q = P["background_sky"]
    assert abs(seen_sky.mean() - q) < 4 * np.sqrt(q * (1 - q) / len(seen_sky))
    assert all(s.background_rgb is not None for s, has in zip(styles, sky) if not has)
    # consecutive draws differ (the generator advances)
    assert len({s.model_dump_json() for s in styles}) == n
