"""What a pipeline is run on: :class:`InferenceInput` (one image with its camera and optional
per-pixel inputs), readers for images and dataset views, and :func:`make_batch`, the pipeline batch
of a list of inputs (the layout of :func:`graspkit.data.dataset.collate_grasp_scenes`).

Used by inference (``graspkit infer``) and by the evaluation protocols alike, so that evaluation
depends on the pipeline, not on the inference app.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import ConfigError, FieldError, InputTypeError, ParameterError, ShapeError
from graspkit.pipeline.pipeline import GraspPipeline

MAP_KEYS: dict[str, str] = {
    "depth": "(H, W) float32 m, camera z, 0 = none (ground truth for scenes)",
    "sensor_depth": "(H, W) float32 m, simulated sensor, 0 = dropout",
    "normals": "(H, W, 3) float32 outward unit normals, OpenCV camera frame, 0 = invalid",
    "normal_valid": "(H, W) bool",
}
"""Per-pixel inputs an :class:`InferenceInput` may carry, by the batch key components consume."""


class InferInputError(ParameterError):
    """An inference input is missing or unusable: an unreadable image / depth / pose file, an
    image whose size or bit depth does not fit the intrinsics, a view that does not exist, a batch
    of differently sized images, or a key a component needs that the input does not provide."""


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
"""File suffixes ``image=<folder>`` takes (case-insensitive)."""


RGB_MODES = ("RGB", "RGBA", "P")
"""PIL modes of 8-bit colour images that :func:`load_image_input` accepts."""


ASPECT_TOL = 0.01
"""Largest relative difference of the x and y scale factors ``rescale_intrinsics`` accepts."""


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


def pose_from_value(value: Any, name: str) -> np.ndarray:
    """A ``(4, 4)`` rigid transform from a nested list / array, checked (raises naming ``name``)."""
    T = np.asarray(value, dtype=np.float64)
    if T.shape != (4, 4):
        raise ShapeError(f"{name}: expected a 4x4 matrix, got shape {T.shape}")
    check_pose(T, name, batch_ndim=0)
    return T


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
        T = pose_from_value(self.T_base_from_cam, f"{self.name}: T_base_from_cam")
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
        T_base_from_cam=pose_from_value(T_base_from_cam, "T_base_from_cam"),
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


__all__ = [
    "ASPECT_TOL",
    "IMAGE_SUFFIXES",
    "MAP_KEYS",
    "RGB_MODES",
    "InferInputError",
    "InferenceInput",
    "camera_for_image",
    "camera_from_list",
    "consumed_keys",
    "load_image_input",
    "load_scene_input",
    "make_batch",
    "pose_from_value",
]
