"""Scene styles: table appearance, lighting and background, and the named seen/unseen sets.

A :class:`SceneStyle` is everything about a rendered frame that is not geometry: how the table
looks (plain, checkerboard or wood-like stripes, procedurally generated as numpy images), how the
scene is lit (a procedural latitude-longitude environment map with a sky gradient and bright
"softboxes", and/or isotropic point lights) and what is seen where camera rays escape.

Conventions:
    * Colours are linear RGB. Reflectances (table colours, background) lie in ``[0, 1]``;
      radiances (sky, softboxes, in W m^-2 sr^-1 per channel) and point-light intensities
      (W sr^-1 per channel) are non-negative.
    * Directions are in the world (robot base) frame, ``+z`` up; the azimuth of a direction is
      ``atan2(y, x)`` (from ``+x`` towards ``+y``), its elevation ``asin(z)`` (0 = horizon).
    * The environment map is stored in Mitsuba's latitude-longitude layout and placed with
      :data:`ENVMAP_TO_WORLD`, which turns Mitsuba's ``+y``-up map so that its zenith is world ``+z``;
      :meth:`EnvironmentLight.radiance` evaluates the same function analytically.

Named styles (:data:`STYLES`; split used as in MonoGraspNet's seen/unseen-scene experiments: train
on the seen ones, evaluate generalisation on the unseen ones, which differ in table texture and
in lighting character):

==================  =======  ======================================================================
name                split    look
==================  =======  ======================================================================
``studio_grey``     seen     plain light-grey table, neutral sky, two softboxes; environment seen
``checker_lab``     seen     grey/white 5 cm checkerboard, cool sky, softbox + point light; grey bg
``wood_desk``       seen     wood-like brown stripes, warm sky, softbox + point light; beige bg
``bright_white``    seen     glossy white table, bright even sky; white background
``dark_slate``      unseen   near-black rough table, dim sky, one strong point light (hard shadows)
``sunset_stripes``  unseen   blue/white striped cloth, low orange sun near the horizon
==================  =======  ======================================================================

Random styles (:func:`random_style`, ``graspkit generate styles=random``): domain randomisation of
the seen split. Every draw is a valid :class:`SceneStyle` with ``split="seen"``; the ranges are
:data:`RANDOM_STYLE_RANGES` and the probabilities :data:`RANDOM_STYLE_PROBABILITIES`. The named
unseen styles' tables (a near-black plain table; blue/white stripes) lie within these ranges and
their lighting is of the same kinds (one point light without softboxes; a small bright low
softbox), though the low sun's orange is more saturated than any drawn light. With random
training styles the unseen split therefore measures generalisation to new combinations of
appearance more than to looks outside training.
"""

from __future__ import annotations

import colorsys
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from graspkit.core.arrays import smoothstep
from graspkit.core.errors import ConfigError


def _unit_rgb(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(np.isfinite(x) and 0.0 <= x <= 1.0 for x in v):
        raise ValueError(f"colour channels must lie in [0, 1], got {v}")
    return v


def _nonneg_rgb(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(np.isfinite(x) and x >= 0.0 for x in v):
        raise ValueError(f"radiance channels must be finite and >= 0, got {v}")
    return v


def _finite3(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(np.isfinite(x) for x in v):
        raise ValueError(f"must be finite, got {v}")
    return v


Reflectance = Annotated[tuple[float, float, float], AfterValidator(_unit_rgb)]
"""Linear RGB reflectance, each channel in ``[0, 1]``."""
Radiance = Annotated[tuple[float, float, float], AfterValidator(_nonneg_rgb)]
"""Linear RGB radiance (or intensity), each channel finite and ``>= 0``."""
Point3 = Annotated[tuple[float, float, float], AfterValidator(_finite3)]

ENVMAP_TO_WORLD = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
"""``(4, 4)`` map from Mitsuba's environment-map frame (``+y`` = zenith) to the world (``+z`` up)."""


class TableAppearance(BaseModel):
    """Look of the table top (and sides).

    Attributes:
        pattern: ``plain`` (``color_a``), ``checker`` (squares of ``period_m / 2``, alternating
            ``color_a``/``color_b``) or ``stripes`` (dark ``color_b`` lines on ``color_a`` along
            the table's x axis, ``stripes_per_period`` per tile; with ``wobble`` and ``grain``
            they look like wood rings, without like a striped cloth).
        period_m: size of one tile of the pattern, metres (texture coordinates are metres).
        roughness: GGX ``alpha`` of the rough-plastic coating (0 = smooth plastic).
        wobble: amplitude of the stripes' sideways wobble, in stripe spacings.
        grain: weight of the fine, stripe-parallel grain noise in ``[0, 1]``.
        texture_seed: seed of the procedural wobble phases and grain.
        texture_resolution: pixels per tile side of the generated ``stripes`` image.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    pattern: Literal["plain", "checker", "stripes"] = "plain"
    color_a: Reflectance = (0.5, 0.5, 0.5)
    color_b: Reflectance = (0.25, 0.25, 0.25)
    period_m: float = Field(default=0.1, gt=0)
    stripes_per_period: int = Field(default=8, ge=1)
    wobble: float = Field(default=0.25, ge=0)
    grain: float = Field(default=0.25, ge=0, le=1)
    roughness: float = Field(default=0.3, ge=0, le=1)
    texture_seed: int = 0
    texture_resolution: int = Field(default=256, ge=8, le=4096)

    def texture_image(self) -> np.ndarray:
        """One tileable period of the pattern, ``(h, w, 3)`` float32 linear reflectance.

        Row ``i`` / column ``j`` cover texture coordinate ``v, u in [0, 1)`` of the tile, where
        ``(u, v) = (x, y) / period_m`` on the table top. ``plain`` is ``(1, 1, 3)``, ``checker``
        ``(2, 2, 3)`` (sample with nearest filtering).
        """
        a, b = np.asarray(self.color_a, np.float32), np.asarray(self.color_b, np.float32)
        if self.pattern == "plain":
            return a.reshape(1, 1, 3).copy()
        if self.pattern == "checker":
            return np.stack([np.stack([a, b]), np.stack([b, a])])
        n = self.texture_resolution
        rng = np.random.default_rng(self.texture_seed)
        u, v = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)  # u: columns, v: rows
        phase_a, phase_b = rng.uniform(0, 2 * np.pi, size=2)
        # Integer frequencies keep everything periodic on the unit tile (seamless tiling).
        wobble = np.sin(2 * np.pi * u + phase_a) + 0.35 * np.sin(4 * np.pi * u + phase_b)
        ring = self.stripes_per_period * v + self.wobble * wobble
        profile = (0.5 + 0.5 * np.cos(2 * np.pi * ring)) ** 4
        grain = np.zeros_like(u)
        for _ in range(6):
            fu, fv = rng.integers(0, 4), rng.integers(20, 90)
            grain += np.sin(2 * np.pi * (fu * u + fv * v) + rng.uniform(0, 2 * np.pi))
        grain = 0.5 + grain / (2.0 * np.sqrt(6.0))
        mix = np.clip((1.0 - self.grain) * profile + self.grain * grain, 0.0, 1.0)[..., None]
        return ((1.0 - mix) * a + mix * b).astype(np.float32)

    def texture_filter(self) -> str:
        """Mitsuba bitmap filter for :meth:`texture_image`: ``nearest`` keeps checker edges crisp."""
        return "nearest" if self.pattern == "checker" else "bilinear"


class Softbox(BaseModel):
    """A bright disc on the environment map (a large, soft light at infinity).

    Attributes:
        azimuth_deg: ``atan2(y, x)`` of its centre direction, degrees.
        elevation_deg: elevation of the centre above the horizon, degrees in ``[-90, 90]``.
        radius_deg: angular radius, degrees in ``(0, 90]`` (edges soften over 20 % of it).
        radiance: added radiance inside the disc.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    azimuth_deg: float
    elevation_deg: float = Field(ge=-90, le=90)
    radius_deg: float = Field(gt=0, le=90)
    radiance: Radiance

    def direction(self) -> np.ndarray:
        """``(3,)`` unit world direction of the centre."""
        az, el = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


class EnvironmentLight(BaseModel):
    """Procedural sky: a gradient from ``horizon`` to ``zenith`` above the horizon, fading to
    ``ground`` below it (over the first ~15 degrees), plus softboxes; everything times ``scale``.

    The sky term is ``horizon + (zenith - horizon) sqrt(sin(elevation))`` for elevation >= 0 and
    ``horizon + (ground - horizon) smoothstep(4 sin(-elevation))`` below.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    zenith: Radiance = (0.8, 0.8, 0.8)
    horizon: Radiance = (1.0, 1.0, 1.0)
    ground: Radiance = (0.3, 0.3, 0.3)
    softboxes: tuple[Softbox, ...] = ()
    scale: float = Field(default=1.0, ge=0)
    height_px: int = Field(default=64, ge=4, le=2048, description="envmap rows; columns = 2 x rows")

    def radiance(self, directions: np.ndarray) -> np.ndarray:
        """Radiance ``(..., 3)`` arriving from unit world ``directions (..., 3)``."""
        d = np.asarray(directions, dtype=np.float64)
        s = np.clip(d[..., 2], -1.0, 1.0)[..., None]
        zen, hor, gnd = (np.asarray(c, np.float64) for c in (self.zenith, self.horizon, self.ground))
        up = hor + (zen - hor) * np.sqrt(np.clip(s, 0.0, 1.0))
        down = hor + (gnd - hor) * smoothstep(4.0 * np.clip(-s, 0.0, 1.0))
        L = np.where(s >= 0.0, up, down)
        for box in self.softboxes:
            delta = np.arccos(np.clip(d @ box.direction(), -1.0, 1.0))
            r, edge = np.deg2rad(box.radius_deg), 0.2 * np.deg2rad(box.radius_deg)
            weight = smoothstep((r + 0.5 * edge - delta) / edge)
            L = L + weight[..., None] * np.asarray(box.radiance)
        return self.scale * L

    def image(self) -> np.ndarray:
        """``(h, 2h, 3)`` float32 envmap in Mitsuba's latitude-longitude layout (to be placed with
        :data:`ENVMAP_TO_WORLD`), sampled at pixel centres."""
        return self.radiance(envmap_directions(self.height_px, 2 * self.height_px)).astype(np.float32)


def envmap_directions(height: int, width: int) -> np.ndarray:
    """World directions ``(height, width, 3)`` of the pixel centres of a Mitsuba envmap placed
    with :data:`ENVMAP_TO_WORLD`.

    Mitsuba's ``envmap`` looks up local direction ``l`` at ``u = atan2(l_x, -l_z) / 2 pi``,
    ``v = acos(l_y) / pi`` (row 0 = zenith); this inverts that mapping and applies the rotation.
    """
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    theta, phi = np.pi * v[:, None], 2.0 * np.pi * u[None, :]
    local = np.stack(
        np.broadcast_arrays(np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)), axis=-1
    )
    return local @ ENVMAP_TO_WORLD[:3, :3].T


class PointLight(BaseModel):
    """Isotropic point light at ``position`` (world, metres) with ``intensity`` (W sr^-1)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    position: Point3
    intensity: Radiance


class SceneStyle(BaseModel):
    """Appearance of a frame apart from its geometry.

    Attributes:
        name: identifier.
        split: ``seen`` (training) or ``unseen`` (held-out evaluation) scene style.
        table: table appearance.
        environment: procedural environment light, or ``None``.
        point_lights: isotropic point lights.
        background_rgb: ``None``: camera rays that escape see the environment map (black if none).
            A colour: directly seen emitters are hidden and escaping primary rays show this linear
            colour, composited with the film's coverage alpha; the environment still lights the
            scene and is still seen in reflections and through glass.
        exposure: multiplies the linear radiance before tone mapping.
        description: free text.

    At least one light (environment or point light) is required.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    split: Literal["seen", "unseen"] = "seen"
    table: TableAppearance = TableAppearance()
    environment: EnvironmentLight | None = EnvironmentLight()
    point_lights: tuple[PointLight, ...] = ()
    background_rgb: Reflectance | None = None
    exposure: float = Field(default=1.0, gt=0)
    description: str = ""

    @model_validator(mode="after")
    def _has_light(self) -> SceneStyle:
        if self.environment is None and not self.point_lights:
            raise ValueError("a style needs an environment light or at least one point light")
        return self


STYLES: dict[str, SceneStyle] = {
    s.name: s
    for s in (
        SceneStyle(
            name="studio_grey",
            split="seen",
            description="plain light-grey table, neutral sky, two softboxes; environment visible",
            table=TableAppearance(pattern="plain", color_a=(0.55, 0.55, 0.55), roughness=0.3),
            environment=EnvironmentLight(
                zenith=(0.7, 0.7, 0.7),
                horizon=(0.9, 0.9, 0.9),
                ground=(0.25, 0.25, 0.25),
                softboxes=(
                    Softbox(azimuth_deg=-60, elevation_deg=55, radius_deg=14, radiance=(6.0, 6.0, 6.0)),
                    Softbox(azimuth_deg=130, elevation_deg=40, radius_deg=10, radiance=(3.0, 3.0, 3.0)),
                ),
            ),
        ),
        SceneStyle(
            name="checker_lab",
            split="seen",
            description="grey/white 5 cm checkerboard, cool sky, softbox and a point light; grey background",
            table=TableAppearance(
                pattern="checker", color_a=(0.7, 0.7, 0.7), color_b=(0.25, 0.25, 0.27), period_m=0.1, roughness=0.4
            ),
            environment=EnvironmentLight(
                zenith=(0.45, 0.55, 0.7),
                horizon=(0.6, 0.65, 0.75),
                ground=(0.2, 0.2, 0.22),
                softboxes=(Softbox(azimuth_deg=20, elevation_deg=60, radius_deg=12, radiance=(5.0, 5.2, 5.6)),),
            ),
            point_lights=(PointLight(position=(0.4, -0.5, 1.2), intensity=(1.0, 1.0, 1.0)),),
            background_rgb=(0.2, 0.22, 0.25),
        ),
        SceneStyle(
            name="wood_desk",
            split="seen",
            description="wood-like brown stripes, warm sky, softbox and a point light; beige background",
            table=TableAppearance(
                pattern="stripes",
                color_a=(0.42, 0.25, 0.12),
                color_b=(0.24, 0.12, 0.05),
                period_m=0.4,
                stripes_per_period=9,
                wobble=0.15,
                grain=0.35,
                roughness=0.25,
                texture_seed=3,
            ),
            environment=EnvironmentLight(
                zenith=(0.7, 0.6, 0.5),
                horizon=(0.9, 0.75, 0.6),
                ground=(0.25, 0.2, 0.15),
                softboxes=(Softbox(azimuth_deg=-120, elevation_deg=50, radius_deg=15, radiance=(5.0, 4.2, 3.4)),),
            ),
            point_lights=(PointLight(position=(-0.3, 0.4, 1.0), intensity=(0.9, 0.8, 0.6)),),
            background_rgb=(0.45, 0.4, 0.33),
        ),
        SceneStyle(
            name="bright_white",
            split="seen",
            description="glossy white table, bright even sky; white background",
            table=TableAppearance(pattern="plain", color_a=(0.8, 0.8, 0.8), roughness=0.12),
            environment=EnvironmentLight(
                zenith=(1.0, 1.0, 1.0),
                horizon=(1.1, 1.1, 1.1),
                ground=(0.5, 0.5, 0.5),
                softboxes=(Softbox(azimuth_deg=90, elevation_deg=75, radius_deg=20, radiance=(2.0, 2.0, 2.0)),),
            ),
            background_rgb=(1.0, 1.0, 1.0),
            exposure=0.8,
        ),
        SceneStyle(
            name="dark_slate",
            split="unseen",
            description="near-black rough table, dim sky, one strong point light (hard shadows); black background",
            table=TableAppearance(pattern="plain", color_a=(0.06, 0.06, 0.07), roughness=0.5),
            environment=EnvironmentLight(
                zenith=(0.12, 0.12, 0.14), horizon=(0.15, 0.15, 0.16), ground=(0.03, 0.03, 0.03)
            ),
            point_lights=(PointLight(position=(0.5, 0.3, 0.9), intensity=(2.5, 2.5, 2.4)),),
            background_rgb=(0.0, 0.0, 0.0),
            exposure=1.5,
        ),
        SceneStyle(
            name="sunset_stripes",
            split="unseen",
            description="blue/white striped cloth, low orange sun near the horizon; environment visible",
            table=TableAppearance(
                pattern="stripes",
                color_a=(0.75, 0.75, 0.72),
                color_b=(0.08, 0.15, 0.45),
                period_m=0.16,
                stripes_per_period=2,
                wobble=0.0,
                grain=0.0,
                roughness=0.6,
                texture_seed=11,
            ),
            environment=EnvironmentLight(
                zenith=(0.25, 0.3, 0.5),
                horizon=(0.9, 0.5, 0.25),
                ground=(0.15, 0.1, 0.08),
                softboxes=(Softbox(azimuth_deg=200, elevation_deg=12, radius_deg=6, radiance=(40.0, 20.0, 7.0)),),
            ),
        ),
    )
}
"""The named styles, by name (see the module docstring)."""


def style_names(split: Literal["seen", "unseen"] | None = None) -> tuple[str, ...]:
    """Names of the named styles, optionally only those of one ``split``, in definition order.

    Example:
        >>> style_names("unseen")
        ('dark_slate', 'sunset_stripes')
    """
    if split not in (None, "seen", "unseen"):
        raise ConfigError(f"split: expected None, 'seen' or 'unseen', got {split!r}")
    return tuple(n for n, s in STYLES.items() if split is None or s.split == split)


def get_style(name: str) -> SceneStyle:
    """The named style ``name``.

    Raises:
        ConfigError: unknown name (the message lists the valid ones).
    """
    try:
        return STYLES[name]
    except KeyError:
        raise ConfigError(f"style: unknown style {name!r}; known styles: {list(STYLES)}") from None


RANDOM_STYLE_RANGES: dict[str, tuple[float, float]] = {
    "table_hue": (0.0, 1.0),
    "table_saturation": (0.0, 0.7),
    "table_value": (0.04, 0.9),
    "table_roughness": (0.05, 0.7),
    "checker_period_m": (0.03, 0.2),
    "stripes_period_m": (0.08, 0.5),
    "stripes_per_period": (1, 10),
    "wobble": (0.0, 0.3),
    "grain": (0.0, 0.5),
    "sky_level": (0.1, 1.1),
    "sky_tint": (0.0, 0.25),
    "ground_fraction": (0.1, 0.5),
    "softbox_count": (0, 2),
    "softbox_elevation_deg": (10.0, 80.0),
    "softbox_radius_deg": (5.0, 20.0),
    "softbox_power": (0.2, 1.5),
    "point_light_count": (0, 2),
    "point_light_radius_m": (0.5, 1.2),
    "point_light_height_m": (0.6, 1.4),
    "point_light_intensity": (0.5, 3.0),
    "light_saturation": (0.0, 0.4),
    "background_value": (0.0, 1.0),
    "exposure": (0.7, 1.5),
}
"""Ranges ``(low, high)`` of :func:`random_style`'s draws (uniform unless said otherwise).

* ``table_*``: the table colours in HSV (``color_b`` is ``color_a``'s hue shifted by up to 0.5 and
  drawn independently in saturation and value), the coating's GGX roughness;
* ``checker_period_m`` / ``stripes_period_m``: the pattern's tile, metres; ``stripes_per_period``,
  ``wobble`` and ``grain`` as in :class:`TableAppearance` (integers inclusive);
* ``sky_level``: the horizon radiance (W m^-2 sr^-1); the zenith is ``sky_level`` times
  ``[0.6, 1.2]``, the ground ``sky_level`` times ``ground_fraction``; each of the three is tinted
  by a hue of saturation up to ``sky_tint``;
* ``softbox_*``: count (inclusive), centre elevation and angular radius (degrees), and *power*,
  the irradiance it delivers at normal incidence (W m^-2): its radiance is power / solid angle
  ``2 pi (1 - cos r)``, so its size does not change how bright it lights the scene;
* ``point_light_*``: count (inclusive; at least 1 when there is no sky), the horizontal distance
  from the table centre and the height (m), the intensity (W sr^-1);
* ``light_saturation``: the saturation of the lights' tint (hue uniform);
* ``background_value``: grey level (HSV value, saturation up to 0.3) of a coloured background;
* ``exposure``: the film's exposure multiplier.
"""

RANDOM_STYLE_PROBABILITIES: dict[str, float] = {
    "plain": 0.35,
    "checker": 0.3,
    "stripes": 0.35,
    "sky": 0.85,
    "background_sky": 0.4,
}
"""Probabilities of :func:`random_style`: the table ``pattern`` (``plain`` / ``checker`` /
``stripes``, summing to 1), an environment light at all (``sky``), and, given a sky, that camera
rays which escape see it (``background_sky``) rather than a coloured background (without a sky
the background is always a colour)."""


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, s, v)
    return (float(r), float(g), float(b))


def random_style(rng: np.random.Generator, name: str = "random") -> SceneStyle:
    """A domain-randomised :class:`SceneStyle` (``split="seen"``) drawn from ``rng``.

    Reproducible: the same generator state gives the same style. Ranges and probabilities are
    :data:`RANDOM_STYLE_RANGES` and :data:`RANDOM_STYLE_PROBABILITIES` (see the module docstring
    for how they relate to the named unseen styles).

    Args:
        rng: the generator to draw from (advanced by the draw).
        name: the style's name (``graspkit generate`` uses ``random/<seed>/<scene_id>``).
    """
    R, P = RANDOM_STYLE_RANGES, RANDOM_STYLE_PROBABILITIES

    def u(key: str) -> float:
        lo, hi = R[key]
        return float(rng.uniform(lo, hi))

    def n(key: str) -> int:
        lo, hi = R[key]
        return int(rng.integers(int(lo), int(hi) + 1))

    def tint(level: float, max_saturation: float) -> tuple[float, float, float]:
        return tuple(level * c for c in _hsv(rng.uniform(), rng.uniform(0.0, max_saturation), 1.0))  # type: ignore[return-value]

    pattern = str(rng.choice(["plain", "checker", "stripes"], p=[P["plain"], P["checker"], P["stripes"]]))
    hue = u("table_hue")
    color_a = _hsv(hue, u("table_saturation"), u("table_value"))
    color_b = _hsv(hue + rng.uniform(0.0, 0.5), u("table_saturation"), u("table_value"))
    table = TableAppearance(
        pattern=pattern,  # type: ignore[arg-type]
        color_a=color_a,
        color_b=color_b,
        period_m=u("checker_period_m") if pattern == "checker" else u("stripes_period_m"),
        stripes_per_period=n("stripes_per_period"),
        wobble=u("wobble"),
        grain=u("grain"),
        roughness=u("table_roughness"),
        texture_seed=int(rng.integers(0, 2**31 - 1)),
    )
    environment = None
    if rng.random() < P["sky"]:
        level = u("sky_level")
        softboxes = []
        for _ in range(n("softbox_count")):
            radius = u("softbox_radius_deg")
            solid_angle = 2.0 * math.pi * (1.0 - math.cos(math.radians(radius)))
            softboxes.append(
                Softbox(
                    azimuth_deg=float(rng.uniform(-180.0, 180.0)),
                    elevation_deg=u("softbox_elevation_deg"),
                    radius_deg=radius,
                    radiance=tint(u("softbox_power") / solid_angle, R["light_saturation"][1]),
                )
            )
        environment = EnvironmentLight(
            zenith=tint(level * rng.uniform(0.6, 1.2), R["sky_tint"][1]),
            horizon=tint(level, R["sky_tint"][1]),
            ground=tint(level * u("ground_fraction"), R["sky_tint"][1]),
            softboxes=tuple(softboxes),
        )
    n_points = n("point_light_count")
    if environment is None:
        n_points = max(n_points, 1)
    point_lights = []
    for _ in range(n_points):
        azimuth, radius = rng.uniform(0.0, 2.0 * math.pi), u("point_light_radius_m")
        position = (radius * math.cos(azimuth), radius * math.sin(azimuth), u("point_light_height_m"))
        point_lights.append(
            PointLight(position=position, intensity=tint(u("point_light_intensity"), R["light_saturation"][1]))
        )
    background = None
    if environment is None or rng.random() >= P["background_sky"]:
        background = _hsv(rng.uniform(), rng.uniform(0.0, 0.3), u("background_value"))
    return SceneStyle(
        name=name,
        split="seen",
        table=table,
        environment=environment,
        point_lights=tuple(point_lights),
        background_rgb=background,
        exposure=u("exposure"),
        description=f"random {pattern} table, {'sky' if environment else 'no sky'}, {n_points} point light(s)",
    )
