"""``graspkit infer``: grasps for one image, written as grasp files, an overlay and a 3D scene.

Input (exactly one of):
    * ``scene=<dataset scene folder> view=<k>``: the view's RGB, intrinsics and ``T_base_from_cam``
      and the scene's platform normal. Per-pixel ground truth (``depth``, ``sensor_depth``,
      ``normals``, ``normal_valid``) and the valid keypoints are handed to the pipeline **only**
      when one of its components consumes them (``normal_source=from_depth`` / ``oracle``,
      ``detector=oracle``); the scene's object meshes go into the 3D scene.
    * ``image=<rgb png/jpg> intrinsics=[fx,fy,cx,cy,width,height] T_base_from_cam=<4x4 nested list | .npy>``,
      and optionally ``depth=<.npy in metres | 16-bit png times depth_scale>`` (handed to a
      depth-consuming normal source and back-projected into the 3D scene) and ``platform_normal``.
      ``width, height`` are the image size the intrinsics were calibrated for: an image of another
      size is refused, unless ``rescale_intrinsics=true`` (a resized image of the same aspect
      ratio: the intrinsics are scaled with :meth:`CameraIntrinsics.resized`). The image must be
      8-bit RGB (``RGB``, ``RGBA`` with alpha dropped, or palette); a 16-bit or grey image is refused.
    * ``image=<folder>``: every image in it (``IMAGE_SUFFIXES``, sorted by name), one camera for all,
      ``batch_size`` images per forward pass, with a progress bar. Outputs go to
      ``out_dir/<image stem>/``; an image that cannot be read or run is skipped and reported by name
      at the end (``out_dir/folder_summary.json``, and a non-zero exit), after every good image's
      outputs are written.

Pipeline: ``checkpoint=<dir>`` (:func:`graspkit.pipeline.checkpoint.load_pipeline`, digests
verified), or the pipeline config groups (``representation``, ``detector``, ``normal_source``,
``head``, ``backbone``, ``crop``) for oracle or untrained runs. ``top_k`` / ``score_threshold``
override the pipeline's when set.

Outputs, in ``out_dir`` (default: the Hydra run directory):

=======================  =======  ============================================================
file                     frame    content (:mod:`graspkit.infer.exports` documents the formats)
=======================  =======  ============================================================
``grasps.npz``           base     graspkit npz: poses, widths, scores, contacts, gripper
``grasps.json``          base     the same as JSON (frame and units stated)
``grasps_graspnet.npy``  camera   GraspNet-1Billion ``(N, 17)`` (``graspnet_frame`` to change)
``grasps_acronym.npz``   base     ACRONYM key names (npz; HDF5 needs h5py)
``overlay.png``          image    contact lines, approach stubs, keypoints, score colours
``scene.glb``            base     table, objects or point cloud, one gripper node per grasp
``summary.json``                  counts, per-stage latency (ms), files and frames, config
=======================  =======  ============================================================

The function API (:func:`infer`) takes a batch of :class:`InferenceInput` (same image size) and
returns one :class:`InferenceResult` per image; :func:`write_outputs` writes one of them.
Device-agnostic: ``device=auto`` picks CUDA when available.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, NonNegativeInt, PositiveFloat, PositiveInt, model_validator

from graspkit.config.schema import ComponentConfig
from graspkit.core import se3
from graspkit.core._array import to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import ConfigError, FieldError, InputTypeError, ParameterError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.infer.exports import save_acronym, save_graspnet, save_grasps_json, save_grasps_npz
from graspkit.infer.overlay import draw_grasp_overlay, save_overlay
from graspkit.infer.scene3d import depth_to_base_points, grasp_scene, save_glb
from graspkit.infer.timing import timed_predict
from graspkit.io import atomic_write_json
from graspkit.pipeline.device import resolve_device
from graspkit.pipeline.pipeline import PIPELINE_HEAD_ARGS, CropConfig, GraspPipeline, PipelineConfig

__all__ = [
    "IMAGE_SUFFIXES",
    "MAP_KEYS",
    "OUTPUT_FILES",
    "InferConfig",
    "InferFolderError",
    "InferInputError",
    "InferenceInput",
    "InferenceResult",
    "build_pipeline",
    "infer",
    "infer_folder",
    "infer_task",
    "load_image_input",
    "load_scene_input",
    "make_batch",
    "resolve_device",
    "resolve_out_dir",
    "write_outputs",
]

MAP_KEYS: dict[str, str] = {
    "depth": "(H, W) float32 m, camera z, 0 = none (ground truth for scenes)",
    "sensor_depth": "(H, W) float32 m, simulated sensor, 0 = dropout",
    "normals": "(H, W, 3) float32 outward unit normals, OpenCV camera frame, 0 = invalid",
    "normal_valid": "(H, W) bool",
}
"""Per-pixel inputs an :class:`InferenceInput` may carry, by the batch key components consume."""

OUTPUT_FILES: dict[str, str] = {
    "grasps_npz": "grasps.npz",
    "grasps_json": "grasps.json",
    "graspnet": "grasps_graspnet.npy",
    "acronym": "grasps_acronym.npz",
    "overlay": "overlay.png",
    "scene": "scene.glb",
    "summary": "summary.json",
}

# head options that GraspPipeline.from_config supplies itself (from the backbone group, the normal
# source and the gripper); the Hydra `head` group node lists the factory's defaults for them
_PIPELINE_SUPPLIED_HEAD_OPTIONS = PIPELINE_HEAD_ARGS


class InferInputError(ParameterError):
    """An inference input is missing or unusable: an unreadable image / depth / pose file, an
    image whose size or bit depth does not fit the intrinsics, a view that does not exist, a batch
    of differently sized images, or a key a component needs that the input does not provide."""


class InferFolderError(InferInputError):
    """``graspkit infer image=<folder>`` finished, but some images failed (named in the message and
    in ``folder_summary.json``); every other image's outputs were written.

    Attributes:
        failed: ``{image file name: reason}``.
    """

    def __init__(self, message: str, failed: Mapping[str, str]) -> None:
        super().__init__(message)
        self.failed = dict(failed)


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
"""File suffixes ``image=<folder>`` takes (case-insensitive)."""
RGB_MODES = ("RGB", "RGBA", "P")
"""PIL modes of 8-bit colour images that :func:`load_image_input` accepts."""
ASPECT_TOL = 0.01
"""Largest relative difference of the x and y scale factors ``rescale_intrinsics`` accepts."""


# ============================================================================================ config
class InferConfig(BaseModel):
    """The ``graspkit infer`` job (``conf/infer.yaml``; see the module docstring)."""

    model_config = ConfigDict(extra="forbid")
    # input: a dataset scene view ...
    scene: str | None = None
    view: NonNegativeInt = 0
    verify: bool = True
    # ... or an image with its camera
    image: str | None = None
    intrinsics: list[float] | None = Field(
        None, description="[fx, fy, cx, cy, width, height]: px, and the image size they were calibrated for"
    )
    rescale_intrinsics: bool = False
    T_base_from_cam: list[list[float]] | str | None = Field(None, description="4x4 nested list or a .npy path")
    depth: str | None = Field(None, description=".npy (metres) or 16-bit .png (times depth_scale)")
    depth_scale: PositiveFloat = 0.001
    platform_normal: tuple[float, float, float] | None = None
    # pipeline
    checkpoint: str | None = None
    representation: ComponentConfig
    detector: ComponentConfig
    normal_source: ComponentConfig
    head: ComponentConfig
    backbone: ComponentConfig
    crop: CropConfig = Field(default_factory=CropConfig)
    top_k: PositiveInt | None = None
    score_threshold: float | None = Field(None, ge=0.0, le=1.0)
    device: str = "auto"
    warmup: NonNegativeInt = 0
    # outputs
    out_dir: str | None = None
    graspnet_frame: Literal["camera", "base"] = "camera"
    graspnet_height: PositiveFloat = 0.02
    overlay_scale: PositiveInt = 4
    point_stride: PositiveInt = 2
    # a folder of images
    batch_size: PositiveInt = 4
    progress: bool = True

    @model_validator(mode="after")
    def _check(self) -> InferConfig:
        from graspkit.bundled import resolve

        # "bundled": the model / sample scene shipped in the package (graspkit.bundled)
        self.checkpoint = resolve(self.checkpoint, "model")
        self.scene = resolve(self.scene, "scene")
        if (self.scene is None) == (self.image is None):
            raise ValueError("give exactly one input: scene=<scene folder> (with view=<k>) or image=<rgb file>")
        if self.scene is not None:
            given = [k for k in ("intrinsics", "T_base_from_cam", "depth", "platform_normal") if getattr(self, k)]
            if given:
                raise ValueError(f"{given}: come from the scene with scene=...; only an image input takes them")
        else:
            missing = [k for k in ("intrinsics", "T_base_from_cam") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"image=... needs {missing} too")
            camera_from_list(self.intrinsics)
            if self.depth is not None and Path(self.image).is_dir():  # type: ignore[arg-type]
                raise ValueError("depth: one depth file cannot go with a folder of images (image=<folder>)")
            if isinstance(self.T_base_from_cam, list):
                _as_pose(self.T_base_from_cam, "T_base_from_cam")
            if self.platform_normal is not None:
                n = np.asarray(self.platform_normal, dtype=np.float64)
                if abs(np.linalg.norm(n) - 1.0) > 1e-6:
                    raise ValueError(f"platform_normal: must be a unit vector, got {list(self.platform_normal)}")
        resolve_device(self.device, check_available=False)
        self.pipeline_config()  # component names and options are checked now
        return self

    def pipeline_config(self) -> PipelineConfig:
        """The :class:`PipelineConfig` of the config groups (used when there is no checkpoint).

        The ``head`` group's node repeats the head factory's defaults for options the pipeline
        supplies itself (``backbone``, ``in_chans``, ...); those are dropped when they still hold
        the default and refused otherwise (set the backbone with the ``backbone`` group).
        """
        from graspkit.config.store import component_node

        defaults = component_node("head", self.head.name)["options"]
        options = dict(self.head.options)
        for key in _PIPELINE_SUPPLIED_HEAD_OPTIONS:
            if key in options:
                if key in defaults and options[key] == defaults[key]:
                    del options[key]
                else:
                    raise ConfigError(
                        f"head.options.{key}={options[key]!r}: set by the pipeline (backbone group, normal source, "
                        "gripper), not by the head's options"
                    )
        extra = {k: v for k, v in (("top_k", self.top_k), ("score_threshold", self.score_threshold)) if v is not None}
        return PipelineConfig(
            representation=self.representation,
            detector=self.detector,
            normal_source=self.normal_source,
            head=ComponentConfig(name=self.head.name, options=options),
            backbone=self.backbone,
            crop=self.crop,
            **extra,
        )


def camera_from_list(values: Any, name: str = "intrinsics") -> CameraIntrinsics:
    """``[fx, fy, cx, cy, width, height]`` (px; the size the camera was calibrated for) -> intrinsics.

    Raises:
        ConfigError: not six numbers, a non-integer size, or intrinsics that describe no usable
            camera (:class:`~graspkit.core.camera.CameraIntrinsics` validation).
    """
    if isinstance(values, CameraIntrinsics):
        return values
    vals = list(values) if isinstance(values, Sequence) and not isinstance(values, str) else None
    if vals is None or len(vals) != 6:
        hint = " (append the image width and height the intrinsics belong to)" if vals and len(vals) == 4 else ""
        raise ConfigError(f"{name}: expected [fx, fy, cx, cy, width, height], got {values!r}{hint}")
    w, h = vals[4], vals[5]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and float(v).is_integer() for v in (w, h)):
        raise ConfigError(f"{name}: width, height must be whole pixel counts, got {w!r}, {h!r}")
    try:
        return CameraIntrinsics(fx=vals[0], fy=vals[1], cx=vals[2], cy=vals[3], width=int(w), height=int(h))
    except ParameterError as e:
        raise ConfigError(f"{name}: {vals} are not usable pinhole intrinsics ({e})") from e


def camera_for_image(cam: CameraIntrinsics, width: int, height: int, *, rescale: bool, where: str) -> CameraIntrinsics:
    """``cam`` if the image is ``width x height``; with ``rescale``, ``cam`` resized to it (same
    aspect ratio within :data:`ASPECT_TOL`).

    Raises:
        InferInputError: a size mismatch without ``rescale``, or a different aspect ratio.
    """
    if (width, height) == (cam.width, cam.height):
        return cam
    sx, sy = width / cam.width, height / cam.height
    if not rescale:
        raise InferInputError(
            f"{where}: the image is {width}x{height} px but the intrinsics are for {cam.width}x{cam.height}; "
            "pass intrinsics for this image, or rescale_intrinsics=true if it is a resized image of that camera"
        )
    if abs(sx / sy - 1.0) > ASPECT_TOL:
        raise InferInputError(
            f"{where}: the image is {width}x{height} px, the intrinsics are for {cam.width}x{cam.height}: a different "
            f"aspect ratio (scale {sx:.4g} x {sy:.4g}) is a crop, not a resize; rescale_intrinsics cannot fix it"
        )
    return cam.resized(width, height)


def _as_pose(value: Any, name: str) -> np.ndarray:
    T = np.asarray(value, dtype=np.float64)
    if T.shape != (4, 4):
        raise ShapeError(f"{name}: expected a 4x4 matrix, got shape {T.shape}")
    check_pose(T, name, batch_ndim=0)
    return T


def resolve_out_dir(out_dir: str | None) -> Path:
    """``out_dir`` if given, else the Hydra run's output directory.

    Raises:
        ConfigError: no ``out_dir`` and no Hydra run (Hydra's compose API sets no HydraConfig).
    """
    from graspkit.config.hydra import job_output_dir

    return job_output_dir(out_dir, "out_dir")


def build_pipeline(conf: InferConfig) -> GraspPipeline:
    """The pipeline: :func:`graspkit.pipeline.checkpoint.load_pipeline` of ``conf.checkpoint``, else composed from
    the config groups (:meth:`InferConfig.pipeline_config`). Explicit ``top_k`` /
    ``score_threshold`` override a checkpoint's.

    Raises:
        InferInputError: the checkpoint directory does not exist.
        CheckpointError: a corrupt, unstamped or unfitting checkpoint
            (:mod:`graspkit.pipeline.checkpoint`).
        ConfigError: a composition error of the pipeline.
    """
    if conf.checkpoint is None:
        return GraspPipeline.from_config(conf.pipeline_config())
    from graspkit.pipeline.checkpoint import load_pipeline

    path = Path(conf.checkpoint)
    if not path.is_dir():
        raise InferInputError(f"checkpoint: {path} is not a directory")
    pipeline = load_pipeline(path)
    if conf.top_k is not None:
        pipeline.top_k = int(conf.top_k)
    if conf.score_threshold is not None:
        pipeline.score_threshold = float(conf.score_threshold)
    return pipeline


# ============================================================================================ inputs
@dataclass(frozen=True, eq=False)
class InferenceInput:
    """One image to run the pipeline on, with its camera (validated on construction).

    Attributes:
        rgb: ``(H, W, 3)`` uint8 sRGB.
        intrinsics: camera of the image (``H = height``, ``W = width``).
        T_base_from_cam: ``(4, 4)`` float64 camera pose in the base frame.
        platform_normal: ``(3,)`` unit normal of the table, base frame.
        maps: per-pixel inputs by batch key (:data:`MAP_KEYS`), handed to components that consume them.
        keypoints: ``(K, 2)`` px ground-truth keypoints ``(u, v)`` (for ``detector=oracle``), or ``None``.
        objects: ``name -> mesh`` in the base frame for the 3D scene, or ``None``.
        table_size: table extent for the 3D scene, metres (``None``: no table).
        name: label used in summaries.
    """

    rgb: np.ndarray
    intrinsics: CameraIntrinsics
    T_base_from_cam: np.ndarray
    platform_normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    maps: Mapping[str, np.ndarray] = field(default_factory=dict)
    keypoints: np.ndarray | None = None
    objects: Mapping[str, Any] | None = None
    table_size: tuple[float, float] | None = (0.6, 0.6)
    name: str = "image"

    def __post_init__(self) -> None:
        if not isinstance(self.intrinsics, CameraIntrinsics):
            raise InputTypeError(
                f"{self.name}: intrinsics: expected a CameraIntrinsics, got {type(self.intrinsics).__name__}"
            )
        H, W = self.intrinsics.height, self.intrinsics.width
        rgb = np.asarray(self.rgb)
        if rgb.shape != (H, W, 3) or rgb.dtype != np.uint8:
            raise ShapeError(
                f"{self.name}: rgb: expected ({H}, {W}, 3) uint8 (the intrinsics' size), got {rgb.dtype} {rgb.shape}"
            )
        T = _as_pose(self.T_base_from_cam, f"{self.name}: T_base_from_cam")
        n = np.asarray(self.platform_normal, dtype=np.float64)
        check_shape(n, (3,), f"{self.name}: platform_normal", batch_ndim=0)
        check_finite(n, f"{self.name}: platform_normal")
        if abs(np.linalg.norm(n) - 1.0) > 1e-6:
            raise ShapeError(f"{self.name}: platform_normal: must be a unit vector, got {n.tolist()}")
        maps = {}
        for key, value in self.maps.items():
            if key not in MAP_KEYS:
                raise FieldError(f"{self.name}: maps: unknown key {key!r}; known: {sorted(MAP_KEYS)}")
            a = np.asarray(value)
            want = (H, W, 3) if key == "normals" else (H, W)
            if a.shape != want:
                raise ShapeError(f"{self.name}: maps[{key!r}]: expected shape {want}, got {a.shape}")
            if key == "normal_valid":
                if a.dtype != bool:
                    raise FieldError(f"{self.name}: maps['normal_valid']: expected bool, got {a.dtype}")
            else:
                a = a.astype(np.float32)
                check_finite(a, f"{self.name}: maps[{key!r}]")
                if key != "normals" and (a < 0).any():
                    raise FieldError(f"{self.name}: maps[{key!r}]: negative depth (0 marks a missing value)")
            maps[key] = a
        kp = None
        if self.keypoints is not None:
            kp = np.asarray(self.keypoints, dtype=np.float32)
            check_shape(kp, (2,), f"{self.name}: keypoints", batch_ndim=1)
            check_finite(kp, f"{self.name}: keypoints")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "T_base_from_cam", T)
        object.__setattr__(self, "platform_normal", n)
        object.__setattr__(self, "maps", maps)
        object.__setattr__(self, "keypoints", kp)


def load_scene_input(path: str | os.PathLike, view: int = 0, *, verify: bool = True) -> InferenceInput:
    """An :class:`InferenceInput` from view ``view`` of a dataset scene folder (module docstring).

    Raises:
        SceneFormatError: no such scene folder, or a corrupt one.
        InferInputError: no such view.
    """
    from graspkit.data.format import load_scene

    scene = load_scene(path, verify=verify)
    try:
        v = scene.view(view)
    except IndexError as e:
        raise InferInputError(f"view: {e}") from e
    objects = {}
    for k, obj in enumerate(scene.objects):
        mesh = obj.world_mesh()
        mesh.visual.face_colors = np.append(np.round(np.asarray(obj.model.color) * 255.0), 255).astype(np.uint8)
        objects[f"{k:02d}_{obj.name}"] = mesh
    table = scene.manifest.generator.config.get("table_size", (0.6, 0.6))
    return InferenceInput(
        rgb=v.rgb,
        intrinsics=v.intrinsics,
        T_base_from_cam=v.T_base_from_cam,
        platform_normal=v.platform_normal,
        maps={
            "depth": v.depth,
            "sensor_depth": v.sensor_depth,
            "normals": v.normals,
            "normal_valid": v.normal_valid,
        },
        keypoints=v.keypoints.pixels[v.keypoints.valid],
        objects=objects,
        table_size=(float(table[0]), float(table[1])),
        name=f"{Path(path).name} view {view}",
    )


def _read_image(path: Path) -> np.ndarray:
    from PIL import Image

    if not path.is_file():
        raise InferInputError(f"image: {path} does not exist")
    try:
        with Image.open(path) as im:
            if im.mode not in RGB_MODES:
                raise InferInputError(
                    f"image: {path} is a {im.mode!r} image ({_MODE_NAMES.get(im.mode, 'not 8-bit RGB')}); "
                    "the pipeline takes 8-bit RGB (convert it, e.g. to 8-bit sRGB PNG)"
                )
            return np.asarray(im.convert("RGB"), dtype=np.uint8)
    except (OSError, ValueError, Image.DecompressionBombError) as e:
        raise InferInputError(f"image: {path} is not a readable image ({e})") from e


_MODE_NAMES = {
    "I;16": "16-bit grey",
    "I;16B": "16-bit grey",
    "I;16L": "16-bit grey",
    "I": "32-bit integer",
    "F": "32-bit float",
    "L": "8-bit grey",
    "LA": "8-bit grey with alpha",
    "1": "1-bit",
    "CMYK": "CMYK",
}


def _read_depth(path: Path, depth_scale: float, H: int, W: int) -> np.ndarray:
    if not path.is_file():
        raise InferInputError(f"depth: {path} does not exist")
    try:
        if path.suffix.lower() == ".npy":
            raw = np.load(path, allow_pickle=False)
        else:
            from PIL import Image

            with Image.open(path) as im:
                raw = np.asarray(im)
    except (OSError, ValueError) as e:
        raise InferInputError(f"depth: {path} is not readable ({e})") from e
    if path.suffix.lower() == ".npy":
        if raw.dtype.kind != "f":
            raise InferInputError(f"depth: {path}: a .npy depth must hold float metres, got {raw.dtype}")
        d = raw.astype(np.float32)
    elif raw.dtype.kind in "ui" and raw.ndim == 2:
        d = (raw.astype(np.float64) * depth_scale).astype(np.float32)
    else:
        raise InferInputError(f"depth: {path}: expected a one-channel integer image, got {raw.dtype} {raw.shape}")
    if d.shape != (H, W):
        raise InferInputError(f"depth: {path} has shape {d.shape}, the image is ({H}, {W})")
    return d


def load_image_input(
    image: str | os.PathLike,
    intrinsics: CameraIntrinsics | Sequence[float],
    T_base_from_cam: Any,
    *,
    depth: str | os.PathLike | None = None,
    depth_scale: float = 0.001,
    platform_normal: Sequence[float] | None = None,
    rescale_intrinsics: bool = False,
) -> InferenceInput:
    """An :class:`InferenceInput` from an 8-bit RGB file (any PIL format; alpha is dropped).

    Args:
        image: RGB image file (PIL mode ``RGB``, ``RGBA`` or ``P``; 16-bit and grey images are refused).
        intrinsics: a :class:`CameraIntrinsics`, or ``[fx, fy, cx, cy, width, height]`` (px, OpenCV;
            ``width, height`` the image size they were calibrated for).
        T_base_from_cam: ``(4, 4)`` (nested list or array) or the path of a ``.npy`` holding it.
        depth: optional depth file: ``.npy`` float metres, or a 16-bit PNG times ``depth_scale``.
        depth_scale: metres per unit of an integer depth image.
        platform_normal: ``(3,)`` unit table normal in the base frame (default ``+z``).
        rescale_intrinsics: accept an image of another size than the intrinsics' (same aspect
            ratio) and scale the intrinsics to it; otherwise a size mismatch is an error.

    Raises:
        InferInputError: missing or unreadable files, an image that is not 8-bit RGB, or a size
            that does not match the intrinsics. ConfigError: bad intrinsics.
        ShapeError, NotARotationError, NonFiniteError: a bad pose.
    """
    if not isinstance(image, (str, os.PathLike)):
        raise InputTypeError(f"image: expected a file path, got {type(image).__name__}")
    path = Path(image)
    rgb = _read_image(path)
    H, W = rgb.shape[:2]
    cam = camera_for_image(camera_from_list(intrinsics), W, H, rescale=rescale_intrinsics, where=f"image: {path}")
    if isinstance(T_base_from_cam, str | os.PathLike):
        tpath = Path(T_base_from_cam)
        if not tpath.is_file():
            raise InferInputError(f"T_base_from_cam: {tpath} does not exist")
        try:
            T_base_from_cam = np.load(tpath, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise InferInputError(f"T_base_from_cam: {tpath} is not a readable .npy ({e})") from e
    maps = {} if depth is None else {"depth": _read_depth(Path(depth), depth_scale, H, W)}
    return InferenceInput(
        rgb=rgb,
        intrinsics=cam,
        T_base_from_cam=_as_pose(T_base_from_cam, "T_base_from_cam"),
        platform_normal=np.asarray(platform_normal if platform_normal is not None else (0.0, 0.0, 1.0), float),
        maps=maps,
        table_size=None if depth is None else (0.6, 0.6),
        name=path.name,
    )


def consumed_keys(pipeline: GraspPipeline) -> dict[str, str]:
    """Batch keys the pipeline's detector and normal source read, beyond ``image`` and ``K``,
    mapped to the consumer's slot."""
    out: dict[str, str] = {}
    for slot in ("detector", "normal_source"):
        for key in getattr(getattr(pipeline, slot), "consumes", ()):
            if key not in ("image", "K"):
                out.setdefault(key, slot)
    return out


def make_batch(
    inputs: Sequence[InferenceInput], consumes: Mapping[str, str] | Iterable[str] = (), device: Any = "cpu"
) -> dict[str, Any]:
    """The pipeline batch of ``B`` inputs (the layout of :func:`graspkit.data.dataset.collate_grasp_scenes`).

    Always ``image (B, 3, H, W)`` float32 in ``[0, 1]``, ``K (B, 3, 3)`` and ``T_base_from_cam
    (B, 4, 4)`` float64, ``platform_normal (B, 3)`` float64; and, only for the consumed keys:
    ``depth`` / ``sensor_depth (B, 1, H, W)`` float32, ``normals (B, 3, H, W)`` float32 (with
    ``normal_valid (B, 1, H, W)`` bool when the inputs have it), ``keypoints (B, Kmax, 2)`` float32
    zero-padded with ``keypoint_mask (B, Kmax)`` bool.

    Raises:
        InferInputError: no inputs, different image sizes, or a consumed key an input lacks.
    """
    if isinstance(inputs, (InferenceInput, str, bytes)) or not isinstance(inputs, Sequence):
        raise InputTypeError(f"inputs: expected a sequence of InferenceInput, got {type(inputs).__name__}")
    wrong = [k for k, i in enumerate(inputs) if not isinstance(i, InferenceInput)]
    if wrong:
        raise InputTypeError(
            f"inputs: entries {wrong[:5]} are not InferenceInput (got {type(inputs[wrong[0]]).__name__})"
        )
    if not inputs:
        raise InferInputError("make_batch: no inputs")
    sizes = {(i.intrinsics.height, i.intrinsics.width) for i in inputs}
    if len(sizes) != 1:
        raise InferInputError(f"make_batch: images of one batch must have one size, got {sorted(sizes)}")
    who = dict(consumes) if isinstance(consumes, Mapping) else {k: "pipeline" for k in consumes}

    def tensor(a: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a)).to(device=device, dtype=dtype)

    batch: dict[str, Any] = {
        "image": tensor(np.stack([i.rgb.transpose(2, 0, 1) for i in inputs]), torch.float32) / 255.0,
        "K": tensor(np.stack([i.intrinsics.K for i in inputs]), torch.float64),
        "T_base_from_cam": tensor(np.stack([i.T_base_from_cam for i in inputs]), torch.float64),
        "platform_normal": tensor(np.stack([i.platform_normal for i in inputs]), torch.float64),
    }
    for key, slot in who.items():
        if key in ("image", "K", "T_base_from_cam", "platform_normal", "keypoint_mask", "normal_valid"):
            continue
        if key == "keypoints":
            lacking = [i.name for i in inputs if i.keypoints is None]
            if lacking:
                raise InferInputError(f"the {slot} consumes 'keypoints' (ground truth), which {lacking} do not provide")
            counts = [len(i.keypoints) for i in inputs]  # type: ignore[arg-type]
            k_max = max(counts)
            kp = np.zeros((len(inputs), k_max, 2), dtype=np.float32)
            for b, i in enumerate(inputs):
                kp[b, : counts[b]] = i.keypoints
            batch["keypoints"] = tensor(kp, torch.float32)
            num = torch.tensor(counts, device=device)
            batch["keypoint_mask"] = torch.arange(k_max, device=device)[None] < num[:, None]
            continue
        if key not in MAP_KEYS:
            raise InferInputError(f"the {slot} consumes {key!r}, which inference inputs cannot provide")
        lacking = [i.name for i in inputs if key not in i.maps]
        if lacking:
            raise InferInputError(f"the {slot} consumes {key!r}, which {lacking} do not provide")
        stacked = np.stack([i.maps[key] for i in inputs])
        if key == "normals":
            batch[key] = tensor(stacked.transpose(0, 3, 1, 2), torch.float32)
            if all("normal_valid" in i.maps for i in inputs):
                batch["normal_valid"] = tensor(np.stack([i.maps["normal_valid"] for i in inputs])[:, None], torch.bool)
        else:
            batch[key] = tensor(stacked[:, None], torch.float32)
    return batch


# ============================================================================================ running
@dataclass(frozen=True, eq=False)
class InferenceResult:
    """The pipeline's output for one :class:`InferenceInput`.

    Attributes:
        input: the input.
        grasps: scored grasps in the base frame (float64, with contacts ``[P1, P2]``).
        keypoints: ``(N, 2)`` px of the detections that were decoded (row ``i`` = grasp ``i``).
        fields: the decoded representation fields ``(N, ...)``.
        dropped: ``reason -> count`` of detections not decoded.
        latency_ms: stage times of the batch the image was in (:mod:`graspkit.infer.timing`).
        batch_size: images in that batch.
        device: where the pipeline ran.
    """

    input: InferenceInput
    grasps: GraspSet
    keypoints: np.ndarray
    fields: dict[str, np.ndarray]
    dropped: dict[str, int]
    latency_ms: dict[str, float]
    batch_size: int
    device: str


def _pipeline_device(pipeline: torch.nn.Module) -> torch.device:
    for t in (*pipeline.parameters(), *pipeline.buffers()):
        return t.device
    return torch.device("cpu")


def infer(
    pipeline: GraspPipeline, inputs: Sequence[InferenceInput], *, device: Any = None, warmup: int = 0
) -> list[InferenceResult]:
    """Run ``pipeline`` on a batch of inputs (one forward pass), timing each stage.

    Args:
        pipeline: the pipeline (moved to ``device`` if given; otherwise its device is used).
        inputs: ``B >= 1`` inputs of one image size.
        device: torch device (``None``: the pipeline's).
        warmup: untimed passes before the timed one (one-time costs: allocation, cuDNN autotuning).

    Returns:
        ``B`` results, in input order.
    """
    if device is not None:
        pipeline.to(device)
    dev = _pipeline_device(pipeline) if device is None else torch.device(device)
    batch = make_batch(inputs, consumed_keys(pipeline), dev)
    for _ in range(int(warmup)):
        pipeline.predict(batch)
    pred, ms = timed_predict(pipeline, batch)
    return [
        InferenceResult(
            input=inp,
            grasps=pred.grasps[b],
            keypoints=pred.keypoints[b].detach().cpu().double().numpy(),
            fields={k: to_numpy(v) for k, v in pred.fields[b].items()},
            dropped=dict(pred.dropped[b]),
            latency_ms=dict(ms),
            batch_size=len(inputs),
            device=str(dev),
        )
        for b, inp in enumerate(inputs)
    ]


def write_outputs(
    result: InferenceResult,
    out_dir: str | os.PathLike,
    *,
    graspnet_frame: Literal["camera", "base"] = "camera",
    graspnet_height: float = 0.02,
    overlay_scale: int = 4,
    point_stride: int = 2,
    extra_summary: Mapping[str, Any] | None = None,
) -> dict[str, Path]:
    """Write every file of :data:`OUTPUT_FILES` for ``result`` into ``out_dir`` (atomically each).

    Returns:
        ``{kind: path}`` of the files written (kinds as in :data:`OUTPUT_FILES`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    inp, grasps = result.input, result.grasps
    T_cam_from_base = se3.pose_inverse(inp.T_base_from_cam)
    paths = {k: out / name for k, name in OUTPUT_FILES.items()}
    gripper = grasps.gripper

    save_grasps_npz(paths["grasps_npz"], grasps)
    save_grasps_json(paths["grasps_json"], grasps)
    if graspnet_frame == "camera":
        to_cam = {"T_target_from_frame": T_cam_from_base, "target_frame": "camera"}
        save_graspnet(paths["graspnet"], grasps, height=graspnet_height, **to_cam)
    else:
        save_graspnet(paths["graspnet"], grasps, height=graspnet_height)
    save_acronym(paths["acronym"], grasps)
    overlay = draw_grasp_overlay(
        inp.rgb,
        grasps,
        inp.intrinsics,
        T_cam_from_frame=T_cam_from_base,
        keypoints=result.keypoints,
        scale=overlay_scale,
        title=inp.name,
    )
    save_overlay(paths["overlay"], overlay)
    points = colors = None
    if not inp.objects and "depth" in inp.maps:
        points, colors = depth_to_base_points(
            inp.maps["depth"], inp.intrinsics, inp.T_base_from_cam, rgb=inp.rgb, stride=point_stride
        )
    scene = grasp_scene(
        grasps,
        gripper=gripper,
        objects=inp.objects,
        points=points,
        point_colors=colors,
        table_size=inp.table_size,
        platform_normal=inp.platform_normal,
    )
    save_glb(paths["scene"], scene)

    scores = np.asarray(to_numpy(grasps.scores), dtype=np.float64) if grasps.scores is not None else np.zeros(0)
    widths = np.asarray(to_numpy(grasps.widths), dtype=np.float64)
    frames = {
        "grasps_npz": "base",
        "grasps_json": "base",
        "graspnet": graspnet_frame,
        "acronym": "base",
        "overlay": "image",
        "scene": "base",
    }
    summary = {
        "input": inp.name,
        "image_size": [inp.intrinsics.width, inp.intrinsics.height],
        "num_grasps": len(grasps),
        "num_detections": len(grasps) + sum(result.dropped.values()),
        "dropped": result.dropped,
        "scores": _stats(scores),
        "widths_m": _stats(widths),
        "latency_ms": result.latency_ms,
        "batch_size": result.batch_size,
        "device": result.device,
        "files": {k: {"path": paths[k].name, "frame": f} for k, f in frames.items()},
        **dict(extra_summary or {}),
    }
    atomic_write_json(paths["summary"], summary, allow_nan=False)
    return paths


def _stats(a: np.ndarray) -> dict[str, float] | None:
    if a.size == 0:
        return None
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean())}


def format_summary_line(result: InferenceResult, out_dir: Path) -> str:
    """The one-line report ``graspkit infer`` prints."""
    ms = result.latency_ms
    n = len(result.grasps)
    scores = result.grasps.scores
    best = f"best {float(np.max(to_numpy(scores))):.2f}, " if n and scores is not None else ""
    dropped = sum(result.dropped.values())
    return (
        f"infer {result.input.name}: {n} grasps ({best}{dropped} dropped) in {ms['total']:.1f} ms "
        f"[detector {ms['detector']:.1f} | normals {ms['normal_source']:.1f} | crops+head {ms['crops_head']:.1f} | "
        f"decode {ms['decode']:.1f}] on {result.device} -> {out_dir}"
    )


def load_input(conf: InferConfig) -> InferenceInput:
    """The input named by ``conf`` (scene view or image)."""
    if conf.scene is not None:
        return load_scene_input(conf.scene, conf.view, verify=conf.verify)
    assert conf.image is not None and conf.intrinsics is not None and conf.T_base_from_cam is not None
    return load_image_input(
        conf.image,
        conf.intrinsics,
        conf.T_base_from_cam,
        depth=conf.depth,
        depth_scale=conf.depth_scale,
        platform_normal=conf.platform_normal,
        rescale_intrinsics=conf.rescale_intrinsics,
    )


def _output_options(conf: InferConfig) -> dict[str, Any]:
    return {
        "graspnet_frame": conf.graspnet_frame,
        "graspnet_height": conf.graspnet_height,
        "overlay_scale": conf.overlay_scale,
        "point_stride": conf.point_stride,
        "extra_summary": {
            "config": conf.model_dump(mode="json"),
            "pipeline": "checkpoint" if conf.checkpoint else "config groups (untrained unless oracle)",
            "torch": torch.__version__,
        },
    }


def infer_task(cfg: Any) -> int:
    """The ``graspkit infer`` Hydra task: validate, run, write the outputs, print one line.

    The output directory is checked (created, writable) before the pipeline is built or run.

    Args:
        cfg: the composed ``infer`` config (``DictConfig``, or a plain mapping).

    Returns:
        The number of grasps written.

    Raises:
        ConfigError: an invalid config (every problem listed). OutputPathError: an unusable
            ``out_dir``. InferInputError, SceneFormatError: unusable inputs. CheckpointError: a bad
            checkpoint. InferFolderError: some images of a folder failed (after the others' outputs
            were written). Errors of the pipeline's components as they are.
    """
    from graspkit.config import validate_config
    from graspkit.io import check_writable_dir

    conf = validate_config(InferConfig, cfg)
    out_dir = check_writable_dir(resolve_out_dir(conf.out_dir), "out_dir")
    device = resolve_device(conf.device)
    if conf.image is not None and Path(conf.image).is_dir():
        return infer_folder(conf, out_dir, device)
    inp = load_input(conf)
    pipeline = build_pipeline(conf)
    [result] = infer(pipeline, [inp], device=device, warmup=conf.warmup)
    write_outputs(result, out_dir, **_output_options(conf))
    print(format_summary_line(result, out_dir))
    return len(result.grasps)


FOLDER_SUMMARY = "folder_summary.json"


def list_images(folder: str | os.PathLike) -> list[Path]:
    """The image files of ``folder`` (suffix in :data:`IMAGE_SUFFIXES`), sorted by name.

    Raises:
        InferInputError: not a folder, or no images in it.
    """
    d = Path(folder)
    if not d.is_dir():
        raise InferInputError(f"image: {d} is not a folder")
    files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InferInputError(f"image: {d} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return files


def infer_folder(conf: InferConfig, out_dir: Path, device: torch.device) -> int:
    """``graspkit infer image=<folder>``: every image of the folder, ``conf.batch_size`` per pass.

    Each image's outputs go to ``out_dir/<stem>/`` as soon as its batch is done. An image that
    cannot be loaded, run or written is recorded and the run goes on (a failing batch is retried
    image by image, so one bad image costs no good one its outputs). ``out_dir/folder_summary.json``
    lists every image with its status, grasp count or the reason it failed.

    Returns:
        The number of grasps written over all images.

    Raises:
        InferInputError: no images in the folder; the pipeline failed on every image.
        InferFolderError: after everything else was written, when some images failed.
    """
    from tqdm import tqdm

    from graspkit.io import atomic_write_json

    assert conf.image is not None and conf.intrinsics is not None and conf.T_base_from_cam is not None
    files = list_images(conf.image)
    stems = [p.stem for p in files]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise InferInputError(f"image: {conf.image}: images share output names {dupes} (same stem, other suffix)")
    pipeline = build_pipeline(conf)
    done: dict[str, int] = {}
    failed: dict[str, str] = {}
    pending: dict[tuple[int, int], list[InferenceInput]] = {}

    def run(batch: list[InferenceInput]) -> None:
        try:
            results = infer(pipeline, batch, device=device, warmup=conf.warmup)
        except Exception as exc:
            if len(batch) == 1:
                failed[batch[0].name] = _reason(exc)
                return
            for one in batch:  # find the culprit; the others still get their outputs
                run([one])
            return
        for res in results:
            try:
                write_outputs(res, out_dir / Path(res.input.name).stem, **_output_options(conf))
            except Exception as exc:
                failed[res.input.name] = _reason(exc)
                continue
            done[res.input.name] = len(res.grasps)

    bar = tqdm(total=len(files), desc=f"infer {Path(conf.image).name}", unit="image", disable=not conf.progress)
    for path in files:
        try:
            inp = load_image_input(
                path,
                conf.intrinsics,
                conf.T_base_from_cam,
                depth_scale=conf.depth_scale,
                platform_normal=conf.platform_normal,
                rescale_intrinsics=conf.rescale_intrinsics,
            )
        except (ParameterError, OSError) as exc:
            failed[path.name] = _reason(exc)
            bar.update()
            continue
        group = pending.setdefault((inp.intrinsics.height, inp.intrinsics.width), [])
        group.append(inp)
        if len(group) == conf.batch_size:
            run(group)
            bar.update(len(group))
            group.clear()
    for group in pending.values():
        if group:
            run(group)
            bar.update(len(group))
    bar.close()
    images = {
        p.name: {"status": "ok", "num_grasps": done[p.name], "out_dir": p.stem}
        if p.name in done
        else {"status": "failed", "reason": failed.get(p.name, "not processed")}
        for p in files
    }
    atomic_write_json(out_dir / FOLDER_SUMMARY, {"folder": str(conf.image), "images": images}, allow_nan=False)
    total = sum(done.values())
    print(f"infer {conf.image}: {len(done)} of {len(files)} images, {total} grasps -> {out_dir}")
    if failed:
        names = ", ".join(f"{name} ({why})" for name, why in sorted(failed.items()))
        raise InferFolderError(
            f"{len(failed)} of {len(files)} images failed (the other {len(done)} were written; "
            f"{out_dir / FOLDER_SUMMARY}): {names}",
            failed,
        )
    return total


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, ParameterError) else f"{type(exc).__name__}: {text}"
