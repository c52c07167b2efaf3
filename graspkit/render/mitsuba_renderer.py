"""Physically based rendering of tabletop scenes with Mitsuba 3, with exact ground-truth geometry.

Two kinds of Mitsuba render make a frame:

* **Images** (:func:`render`): a unidirectional path tracer (``path``; paths of at most
  ``max_depth`` segments, Russian roulette from depth 5) with ``spp`` independent samples per
  pixel and a box pixel filter (each pixel is the mean radiance over its area). Materials
  (plastic and metal wrapped in ``twosided``, so inward-wound faces do not render black):

  ==============  =====================================================================================
  class           Mitsuba BSDF
  ==============  =====================================================================================
  ``normal``      ``roughplastic`` (GGX, ``alpha = roughness``, default 0.1, ``int_ior`` 1.49) with
                  ``diffuse_reflectance = rgb``; ``plastic`` when ``roughness = 0``
  ``reflective``  ``roughconductor`` (GGX, default ``alpha`` 0.05) with measured aluminium (``"Al"``)
                  and ``specular_reflectance = rgb`` as a tint; ``conductor`` when ``roughness = 0``
  ``transparent`` ``dielectric`` glass, ``int_ior`` 1.5 against air, ``specular_transmittance = rgb``;
                  ``roughdielectric`` when ``roughness > 0``. Refraction is real: use ``max_depth``
                  >= 8 so that light can pass through a glass object and reach what is behind it.
  the table       ``roughplastic`` with the style's procedural bitmap texture (``plastic`` if its
                  roughness is 0)
  ==============  =====================================================================================

* **Geometry** (:func:`render_geometry`, also run by :func:`render`): Mitsuba's ``aov``
  integrator (hit position, shading and geometric normal, shape index) with one ray through
  each pixel *centre* (a stratified sampler without jitter), in the scene and again in the
  scene without its transparent objects. Depth is the camera-frame ``z`` of the hit position
  (Mitsuba's own ``depth`` AOV is the ray length, not ``z``), normals are rotated into the
  OpenCV camera frame and turned towards the camera.

Camera: the OpenCV camera ``T_world_from_cam`` (x right, y down, z forward) becomes a Mitsuba
``perspective`` sensor, whose local frame has x to the *left* and y *up*; so
``to_world = T_world_from_cam @ diag(-1, -1, 1, 1)`` (a rotation by pi about the optical axis).
The field of view is ``2 atan(W / (2 fx))`` along x. Mitsuba puts the optical axis at the
continuous film coordinate ``W / 2 - principal_point_offset_x * W`` (pixel ``i`` spans
``[i, i + 1]``, so OpenCV's ``u`` is that coordinate minus 0.5; measured with Mitsuba 3.9 and
pinned by the tests), hence ``principal_point_offset_x = ((W - 1) / 2 - cx) / W`` and likewise
for y with ``H`` and ``cy``. Mitsuba has one focal length: ``fx`` must equal ``fy``.

The Mitsuba variant is an argument (default ``"scalar_rgb"``, CPU, multi-threaded over image
blocks; set the thread count with ``drjit.set_thread_count``). It is set process-wide with
``mitsuba.set_variant``. Any RGB or spectral variant the installed Mitsuba offers is accepted
(mono variants are not, the output is RGB); only ``scalar_rgb`` is tested, and the LLVM variants
abort on some CPUs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.core.arrays import as_float_array, to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_pose
from graspkit.core.errors import ConfigError, ContextError, ShapeError
from graspkit.render.scene import (
    NO_INSTANCE,
    TABLE_INSTANCE,
    GeometryLayer,
    RenderObject,
    RenderResult,
    SceneGeometry,
    TableGeometry,
)
from graspkit.render.styles import ENVMAP_TO_WORLD, SceneStyle

DEFAULT_VARIANT = "scalar_rgb"
GLASS_IOR = 1.5
PLASTIC_IOR = 1.49
METAL = "Al"
DEFAULT_ROUGHNESS = {"normal": 0.1, "reflective": 0.05, "transparent": 0.0}
NEAR_CLIP_M = 1e-3
FAR_CLIP_M = 1e3

_OPENCV_FROM_MITSUBA_CAM = np.diag([-1.0, -1.0, 1.0, 1.0])
_TABLE_ID = "table"
_AOVS = "pos:position,sh:sh_normal,gn:geo_normal,idx:shape_index"


def _object_id(index: int) -> str:
    return f"object_{index:05d}"


def _instance_of_shape_id(shape_id: str) -> int:
    if shape_id == _TABLE_ID:
        return TABLE_INSTANCE
    if shape_id.startswith("object_"):
        return int(shape_id[len("object_") :]) + 1
    raise ShapeError(f"scene: unexpected shape {shape_id!r}")  # pragma: no cover - we name every shape


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """sRGB transfer curve (IEC 61966-2-1) of linear values in ``[0, 1]`` (clipped first):
    ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x^(1/2.4) - 0.055``.

    Example:
        >>> srgb_encode(np.array([0.0, 0.18, 1.0])).round(4).tolist()
        [0.0, 0.4614, 1.0]
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _import_mitsuba(variant: str) -> Any:
    import mitsuba as mi

    if not isinstance(variant, str) or variant not in mi.variants():
        raise ConfigError(f"variant: {variant!r} is not a variant of the installed Mitsuba; available: {mi.variants()}")
    if "mono" in variant:
        raise ConfigError(f"variant: {variant!r} is monochrome; the renderer needs an RGB or spectral variant")
    mi.set_variant(variant)
    return mi


def _check_inputs(
    objects: Sequence[RenderObject], intrinsics: CameraIntrinsics, T_world_from_cam: np.ndarray
) -> tuple[tuple[RenderObject, ...], np.ndarray]:
    objects = tuple(objects)
    for k, obj in enumerate(objects):
        if not isinstance(obj, RenderObject):
            raise ConfigError(f"objects[{k}]: expected a RenderObject, got {type(obj).__name__}")
    if not isinstance(intrinsics, CameraIntrinsics):
        raise ContextError(f"intrinsics: expected CameraIntrinsics, got {type(intrinsics).__name__}")
    if abs(intrinsics.fx - intrinsics.fy) > 1e-6 * max(intrinsics.fx, intrinsics.fy):
        raise ContextError(
            f"intrinsics: Mitsuba's perspective camera has square pixels; fx ({intrinsics.fx}) must equal "
            f"fy ({intrinsics.fy})"
        )
    T = as_float_array(to_numpy(T_world_from_cam))
    check_pose(T, "T_world_from_cam", batch_ndim=0)
    return objects, T.astype(np.float64)


def _sensor_dict(
    mi: Any, intrinsics: CameraIntrinsics, T_world_from_cam: np.ndarray, sampler: dict, pixel_format: str
) -> dict:
    W, H = intrinsics.width, intrinsics.height
    return {
        "type": "perspective",
        "fov_axis": "x",
        "fov": float(np.rad2deg(2.0 * np.arctan(W / (2.0 * intrinsics.fx)))),
        "principal_point_offset_x": float(((W - 1) / 2.0 - intrinsics.cx) / W),
        "principal_point_offset_y": float(((H - 1) / 2.0 - intrinsics.cy) / H),
        "near_clip": NEAR_CLIP_M,
        "far_clip": FAR_CLIP_M,
        "to_world": mi.ScalarTransform4f(T_world_from_cam @ _OPENCV_FROM_MITSUBA_CAM),
        "sampler": sampler,
        "film": {
            "type": "hdrfilm",
            "width": W,
            "height": H,
            "rfilter": {"type": "box"},
            "pixel_format": pixel_format,
            "component_format": "float32",
        },
    }


def _mesh(
    mi: Any,
    name: str,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    uv: np.ndarray | None = None,
    bsdf: dict | None = None,
) -> Any:
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh(
        name,
        vertex_count=len(vertices),
        face_count=len(faces),
        props=props,
        has_vertex_normals=normals is not None,
        has_vertex_texcoords=uv is not None,
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = np.ascontiguousarray(vertices, dtype=np.float32).ravel()
    params["faces"] = np.ascontiguousarray(faces, dtype=np.uint32).ravel()
    if normals is not None:
        params["vertex_normals"] = np.ascontiguousarray(normals, dtype=np.float32).ravel()
    if uv is not None:
        params["vertex_texcoords"] = np.ascontiguousarray(uv, dtype=np.float32).ravel()
    params.update()
    return mesh


def _rgb(value: Sequence[float]) -> dict:
    return {"type": "rgb", "value": [float(c) for c in value]}


def object_bsdf(obj: RenderObject) -> dict:
    """Mitsuba BSDF dictionary of ``obj`` (see the module docstring for the mapping)."""
    alpha = DEFAULT_ROUGHNESS[obj.material] if obj.roughness is None else float(obj.roughness)
    if obj.material == "normal":
        d = {"type": "roughplastic" if alpha > 0 else "plastic", "diffuse_reflectance": _rgb(obj.rgb)}
        d["int_ior"] = PLASTIC_IOR
    elif obj.material == "reflective":
        d = {"type": "roughconductor" if alpha > 0 else "conductor", "material": METAL}
        d["specular_reflectance"] = _rgb(obj.rgb)
    else:
        d = {"type": "roughdielectric" if alpha > 0 else "dielectric", "int_ior": GLASS_IOR, "ext_ior": "air"}
        d["specular_transmittance"] = _rgb(obj.rgb)
    if alpha > 0:
        d.update(distribution="ggx", alpha=alpha)
    # Plastic and metal are one-sided in Mitsuba: a mesh with some faces wound inwards would show
    # them black. Glass stays one-sided, its orientation says which side is inside.
    return d if obj.material == "transparent" else {"type": "twosided", "bsdf": d}


def _table_bsdf(mi: Any, style: SceneStyle) -> dict:
    app = style.table
    image = app.texture_image()
    if image.shape[:2] == (1, 1):
        reflectance = _rgb(image[0, 0])
    else:
        reflectance = {
            "type": "bitmap",
            "bitmap": mi.Bitmap(np.ascontiguousarray(image, dtype=np.float32)),
            "filter_type": app.texture_filter(),
            "wrap_mode": "repeat",
            "to_uv": mi.ScalarTransform4f().scale([1.0 / app.period_m, 1.0 / app.period_m, 1.0]),
        }
    d = {"type": "roughplastic" if app.roughness > 0 else "plastic", "diffuse_reflectance": reflectance}
    d["int_ior"] = PLASTIC_IOR
    if app.roughness > 0:
        d.update(distribution="ggx", alpha=app.roughness)
    return d


@dataclass(frozen=True, eq=False)
class _Prepared:
    """An object with its world-frame mesh arrays, computed once per call."""

    index: int
    obj: RenderObject
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray


def _prepare(objects: Sequence[RenderObject]) -> list[_Prepared]:
    return [_Prepared(k, obj, *obj.world_mesh_arrays()) for k, obj in enumerate(objects)]


def _shapes(mi: Any, objects: Sequence[_Prepared], table: TableGeometry, style: SceneStyle | None) -> dict:
    V, F, uv = table.mesh_arrays()
    shapes = {_TABLE_ID: _mesh(mi, _TABLE_ID, V, F, uv=uv, bsdf=None if style is None else _table_bsdf(mi, style))}
    for p in objects:
        name = _object_id(p.index)
        bsdf = None if style is None else object_bsdf(p.obj)
        shapes[name] = _mesh(mi, name, p.vertices, p.faces, normals=p.normals, bsdf=bsdf)
    return shapes


def _emitters(mi: Any, style: SceneStyle) -> dict:
    out: dict[str, dict] = {}
    if style.environment is not None:
        out["environment"] = {
            "type": "envmap",
            "bitmap": mi.Bitmap(np.ascontiguousarray(style.environment.image(), dtype=np.float32)),
            "to_world": mi.ScalarTransform4f(ENVMAP_TO_WORLD),
        }
    for i, light in enumerate(style.point_lights):
        out[f"point_light_{i}"] = {
            "type": "point",
            "position": [float(c) for c in light.position],
            "intensity": _rgb(light.intensity),
        }
    return out


def _cast_geometry(
    mi: Any,
    objects: Sequence[_Prepared],
    table: TableGeometry,
    intrinsics: CameraIntrinsics,
    T_world_from_cam: np.ndarray,
) -> GeometryLayer:
    sampler = {"type": "stratified", "sample_count": 1, "jitter": False}  # one ray per pixel centre
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "aov", "aovs": _AOVS},
            "sensor": _sensor_dict(mi, intrinsics, T_world_from_cam, sampler, "rgb"),
            **_shapes(mi, objects, table, None),
        }
    )
    img = np.asarray(mi.render(scene, spp=1), dtype=np.float64)
    pos, sh, gn, idx = img[..., 0:3], img[..., 3:6], img[..., 6:9], img[..., 9]
    # The shape_index AOV is 1 + the shape's position in scene.shapes(), 0 for no hit.
    lut = np.array([NO_INSTANCE] + [_instance_of_shape_id(s.id()) for s in scene.shapes()], dtype=np.int32)
    instance = lut[np.rint(idx).astype(np.int64)]
    hit = instance != NO_INSTANCE

    R, t = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    p_cam = (pos - t) @ R  # R^T (p - t), row-vector form
    ray = p_cam / np.maximum(np.linalg.norm(p_cam, axis=-1, keepdims=True), 1e-30)
    n_sh, n_geo = sh @ R, gn @ R
    # Turn the surface towards the camera by its geometric normal, then make sure the (interpolated)
    # shading normal does not face away either by removing its component along the ray.
    side = np.where(np.sum(n_geo * ray, axis=-1, keepdims=True) > 0.0, -1.0, 1.0)
    n = side * n_sh
    along = np.sum(n * ray, axis=-1, keepdims=True)
    n = np.where(along > 0.0, n - along * ray, n)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(norm > 1e-6, n / np.where(norm > 1e-6, norm, 1.0), side * n_geo)
    return GeometryLayer(
        depth=np.where(hit, p_cam[..., 2], 0.0).astype(np.float32),
        normals=np.where(hit[..., None], n, 0.0).astype(np.float32),
        instance=instance,
    )


def render_geometry(
    objects: Sequence[RenderObject],
    intrinsics: CameraIntrinsics,
    T_world_from_cam: np.ndarray,
    *,
    table: TableGeometry | None = None,
    variant: str = DEFAULT_VARIANT,
) -> SceneGeometry:
    """Ground-truth depth, normals and instance ids at the pixel centres (no shading).

    Args:
        objects: the scene's objects; ``objects[k]`` gets instance id ``k + 1``.
        intrinsics: pinhole camera with ``fx == fy``.
        T_world_from_cam: ``(4, 4)`` OpenCV camera pose (x right, y down, z forward) in the world.
        table: table box (default :class:`TableGeometry()`).
        variant: Mitsuba variant.

    Returns:
        :class:`SceneGeometry` (first hit and the see-through layer without transparent objects).

    Raises:
        ConfigError: unknown variant or a non-:class:`RenderObject` in ``objects``.
        ContextError: ``fx != fy``.
        ShapeError, NonFiniteError, NotARotationError: bad ``T_world_from_cam``.
    """
    objects, T_world_from_cam = _check_inputs(objects, intrinsics, T_world_from_cam)
    mi = _import_mitsuba(variant)
    return _render_geometry(mi, _prepare(objects), intrinsics, T_world_from_cam, table)


def _render_geometry(
    mi: Any,
    prepared: list[_Prepared],
    intrinsics: CameraIntrinsics,
    T_world_from_cam: np.ndarray,
    table: TableGeometry | None,
) -> SceneGeometry:
    table = TableGeometry() if table is None else table
    first = _cast_geometry(mi, prepared, table, intrinsics, T_world_from_cam)
    opaque = [p for p in prepared if p.obj.material != "transparent"]
    behind = first if len(opaque) == len(prepared) else _cast_geometry(mi, opaque, table, intrinsics, T_world_from_cam)
    objects = [p.obj for p in prepared]
    return SceneGeometry(
        depth=first.depth,
        normals=first.normals,
        instance=first.instance,
        see_through=behind,
        materials=tuple(o.material for o in objects),
        intrinsics=intrinsics,
        T_world_from_cam=T_world_from_cam,
    )


def render(
    objects: Sequence[RenderObject],
    intrinsics: CameraIntrinsics,
    T_world_from_cam: np.ndarray,
    style: SceneStyle,
    *,
    table: TableGeometry | None = None,
    spp: int = 32,
    seed: int = 0,
    variant: str = DEFAULT_VARIANT,
    max_depth: int = 10,
) -> RenderResult:
    """Path-trace a tabletop scene and return images with exact ground-truth geometry.

    Args:
        objects: the scene's objects; ``objects[k]`` gets instance id ``k + 1``.
        intrinsics: pinhole camera with ``fx == fy``.
        T_world_from_cam: ``(4, 4)`` OpenCV camera pose (x right, y down, z forward) in the world.
        style: table appearance, lights, background, exposure.
        table: table box (default :class:`TableGeometry()`).
        spp: samples per pixel (>= 1).
        seed: sampler seed in ``[0, 2^32)``; the image is a deterministic function of the seed.
        variant: Mitsuba variant.
        max_depth: longest light path in segments (>= 1; 1 = only directly seen emitters).

    Returns:
        :class:`RenderResult` (``rgb`` display image in [0, 1], ``rgb_linear``, ``depth``,
        ``normals``, ``instance``, ``see_through``, ...).

    Raises:
        ConfigError: bad ``spp``, ``seed``, ``max_depth``, ``style`` or ``variant``.
        ContextError: ``fx != fy``.
        ShapeError, NonFiniteError, NotARotationError: bad ``T_world_from_cam``.
    """
    if not isinstance(style, SceneStyle):
        raise ConfigError(f"style: expected a SceneStyle (see graspkit.render.styles), got {type(style).__name__}")
    for name, value, low in (("spp", spp, 1), ("max_depth", max_depth, 1), ("seed", seed, 0)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < low:
            raise ConfigError(f"{name}: expected an integer >= {low}, got {value!r}")
    if seed >= 2**32:
        raise ConfigError(f"seed: expected an integer < 2**32, got {seed}")
    objects, T_world_from_cam = _check_inputs(objects, intrinsics, T_world_from_cam)
    mi = _import_mitsuba(variant)
    prepared = _prepare(objects)
    geometry = _render_geometry(mi, prepared, intrinsics, T_world_from_cam, table)
    table = TableGeometry() if table is None else table
    hide_background = style.background_rgb is not None
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": int(max_depth), "hide_emitters": hide_background},
            "sensor": _sensor_dict(
                mi, intrinsics, geometry.T_world_from_cam, {"type": "independent", "sample_count": int(spp)}, "rgba"
            ),
            **_shapes(mi, prepared, table, style),
            **_emitters(mi, style),
        }
    )
    img = np.asarray(mi.render(scene, spp=int(spp), seed=int(seed)), dtype=np.float64)
    linear, alpha = style.exposure * img[..., :3], np.clip(img[..., 3:4], 0.0, 1.0)
    if hide_background:
        # Hidden emitters contribute 0 where primary rays escape: premultiplied colour, alpha = coverage.
        linear = linear + (1.0 - alpha) * np.asarray(style.background_rgb)
    return RenderResult(
        depth=geometry.depth,
        normals=geometry.normals,
        instance=geometry.instance,
        see_through=geometry.see_through,
        materials=geometry.materials,
        intrinsics=geometry.intrinsics,
        T_world_from_cam=geometry.T_world_from_cam,
        rgb=srgb_encode(linear).astype(np.float32),
        rgb_linear=linear.astype(np.float32),
    )
