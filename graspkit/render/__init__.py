"""Rendering of tabletop scenes: Mitsuba 3 path tracing with exact ground truth, scene styles,
and a simulated depth sensor.

* :mod:`graspkit.render.scene` — :class:`RenderObject`, :class:`TableGeometry` and the result
  types (:class:`GeometryLayer`, :class:`SceneGeometry`, :class:`RenderResult`).
* :mod:`graspkit.render.mitsuba_renderer` — :func:`render` (images + ground truth) and
  :func:`render_geometry` (ground truth only). Mitsuba is imported when first used.
* :mod:`graspkit.render.styles` — :class:`SceneStyle`, the named seen/unseen styles and
  :func:`random_style` (domain randomisation).
* :mod:`graspkit.render.sensor` — :func:`simulate_sensor_depth` and :class:`DepthSensorModel`.

Frames: world = robot base frame (z up, table top at z = 0); camera = OpenCV (x right, y down,
z forward); depth = camera z in metres, 0 = invalid; instance ids -1 nothing, 0 table,
k = object k - 1 (``NO_INSTANCE`` and ``TABLE_INSTANCE``, re-exported from
:mod:`graspkit.data.format`, the scene format the renderer writes); ``MATERIAL_CLASSES`` is
re-exported from :mod:`graspkit.data.objects`.
"""

from graspkit.render.mitsuba_renderer import render, render_geometry, srgb_encode
from graspkit.render.scene import (
    MATERIAL_CLASSES,
    NO_INSTANCE,
    TABLE_INSTANCE,
    GeometryLayer,
    RenderObject,
    RenderResult,
    SceneGeometry,
    TableGeometry,
)
from graspkit.render.sensor import DepthSensorModel, metal_dropout_probability, simulate_sensor_depth
from graspkit.render.styles import (
    RANDOM_STYLE_PROBABILITIES,
    RANDOM_STYLE_RANGES,
    STYLES,
    EnvironmentLight,
    PointLight,
    SceneStyle,
    Softbox,
    TableAppearance,
    get_style,
    random_style,
    style_names,
)

__all__ = [
    "MATERIAL_CLASSES",
    "NO_INSTANCE",
    "RANDOM_STYLE_PROBABILITIES",
    "RANDOM_STYLE_RANGES",
    "STYLES",
    "TABLE_INSTANCE",
    "DepthSensorModel",
    "EnvironmentLight",
    "GeometryLayer",
    "PointLight",
    "RenderObject",
    "RenderResult",
    "SceneGeometry",
    "SceneStyle",
    "Softbox",
    "TableAppearance",
    "TableGeometry",
    "get_style",
    "metal_dropout_probability",
    "random_style",
    "render",
    "render_geometry",
    "simulate_sensor_depth",
    "srgb_encode",
    "style_names",
]
