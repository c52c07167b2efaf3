"""Reading a BOP dataset (bop_toolkit layout) into validated numpy records.

Layout read (``<root>`` = the dataset folder, ``<split>`` e.g. ``test``, ``train_real``)::

    <root>/models/obj_XXXXXX.ply          object meshes, millimetres (any units: ``model_scale``)
    <root>/models/models_info.json        {obj_id: {diameter, min_x, ...}}   (optional)
    <root>/<split>/XXXXXX/                one BOP scene
        rgb/YYYYYY.png | .jpg             8-bit colour (greyscale is expanded to RGB)
        depth/YYYYYY.png                  uint16; depth in mm = value * depth_scale
        scene_camera.json                 {im_id: {cam_K: [9], depth_scale: float,
                                                   cam_R_w2c: [9], cam_t_w2c: [3] mm (optional)}}
        scene_gt.json                     {im_id: [{obj_id, cam_R_m2c: [9], cam_t_m2c: [3] mm}, ...]}

Conventions: BOP camera frames are OpenCV (x right, y down, z forward), ``cam_R_m2c`` is row-major
``R_cam_from_model`` and ``p_cam = R p_model + t``; every length is converted to metres here
(depth ``value * depth_scale / 1000``, translations ``/ 1000``, model vertices ``* model_scale``).

Every problem raises :class:`BopFormatError` naming the file and the key (``scene_gt.json: 3[1].cam_R_m2c``);
an image whose objects lack a model raises :class:`BopMissingModelError` naming the objects.
Nothing is read lazily: :func:`read_bop_split` checks every listed file before any import starts.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import rotation_error
from graspkit.core.errors import GraspkitError

__all__ = [
    "BopFormatError",
    "BopGroundTruth",
    "BopImage",
    "BopMissingModelError",
    "load_bop_mesh",
    "model_path",
    "project_to_rotation",
    "read_bop_split",
    "read_depth_m",
    "read_rgb",
]

ROTATION_TOL = 1e-3
"""Largest accepted :func:`~graspkit.core.checks.rotation_error` of a stored BOP rotation (the
JSON files keep ~8 digits); accepted ones are projected onto SO(3) by :func:`project_to_rotation`."""

_SCENE_RE = re.compile(r"^\d{6,}$")  # bop_toolkit writes {:06d}: more digits past 999999


class BopFormatError(GraspkitError, ValueError):
    """A BOP dataset breaks the format: a missing file or key, unreadable JSON or image, a pose
    that is not a rotation, images of different sizes, no ``depth_scale``. Names file and key."""


class BopMissingModelError(BopFormatError):
    """An image shows objects whose mesh is not in ``models/`` (names the image and the ids)."""


@dataclass(frozen=True, eq=False)
class BopGroundTruth:
    """One annotated object instance of an image.

    Attributes:
        obj_id: the BOP object id (``models/obj_{obj_id:06d}.ply``).
        T_cam_from_model: ``(4, 4)`` float64, metres, rotation projected onto SO(3).
    """

    obj_id: int
    T_cam_from_model: np.ndarray


@dataclass(frozen=True, eq=False)
class BopImage:
    """One BOP image, its camera and annotations (files checked, pixels not read yet).

    Attributes:
        scene_id, im_id: BOP ids.
        rgb_path, depth_path: the image files.
        K: ``(3, 3)`` float64 intrinsic matrix (pixels).
        width, height: image size, px (read from the RGB header, equal to the depth image's).
        depth_scale: mm per depth unit.
        gt: the annotated objects, in ``scene_gt.json`` order (instance ``k + 1`` = ``gt[k]``).
        T_cam_from_world: ``(4, 4)`` metres from ``cam_R_w2c``/``cam_t_w2c``, or None.
    """

    scene_id: int
    im_id: int
    rgb_path: Path
    depth_path: Path
    K: np.ndarray
    width: int
    height: int
    depth_scale: float
    gt: tuple[BopGroundTruth, ...]
    T_cam_from_world: np.ndarray | None

    @property
    def name(self) -> str:
        """``"<scene>/<im>"`` as BOP numbers them, e.g. ``"000001/000003"``."""
        return f"{self.scene_id:06d}/{self.im_id:06d}"

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_K(self.K, self.width, self.height)


def model_path(root: str | os.PathLike, obj_id: int) -> Path:
    """``<root>/models/obj_{obj_id:06d}.ply``."""
    return Path(root) / "models" / f"obj_{int(obj_id):06d}.ply"


def project_to_rotation(R: np.ndarray) -> np.ndarray:
    """Nearest proper rotation (Frobenius norm) of ``(..., 3, 3)`` ``R``: ``U diag(1, 1, det) V^T``."""
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.broadcast_to(np.eye(3), R.shape).copy()
    D[..., 2, 2] = d
    return U @ D @ Vt


def _load_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        raise BopFormatError(f"{path}: missing") from e
    except (OSError, UnicodeDecodeError) as e:
        raise BopFormatError(f"{path}: unreadable ({type(e).__name__}: {e})") from e
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise BopFormatError(f"{path}: invalid JSON ({e})") from e


def _numbers(value: Any, n: int, where: str) -> np.ndarray:
    ok = (
        isinstance(value, list)
        and len(value) == n
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise BopFormatError(f"{where}: expected a list of {n} numbers, got {str(value)[:80]}")
    a = np.asarray(value, dtype=np.float64)
    if not np.isfinite(a).all():
        raise BopFormatError(f"{where}: contains NaN or inf")
    return a


def _key(entry: Any, key: str, where: str) -> Any:
    if not isinstance(entry, dict):
        raise BopFormatError(f"{where}: expected a JSON object, got {type(entry).__name__}")
    if key not in entry:
        raise BopFormatError(f"{where}.{key}: missing")
    return entry[key]


def _pose(R_list: Any, t_list: Any, where: str, key_R: str, key_t: str, rotation_tol: float) -> np.ndarray:
    R = _numbers(R_list, 9, f"{where}.{key_R}").reshape(3, 3)
    err = float(rotation_error(R))
    if not err <= rotation_tol:
        raise BopFormatError(
            f"{where}.{key_R}: not a rotation (max |R^T R - I| + |det R - 1| = {err:.3g} > {rotation_tol:g})"
        )
    T = np.eye(4)
    T[:3, :3] = project_to_rotation(R)
    T[:3, 3] = _numbers(t_list, 3, f"{where}.{key_t}") / 1000.0
    return T


def _image_size(path: Path) -> tuple[int, int, str]:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.width, im.height, im.mode
    except FileNotFoundError as e:
        raise BopFormatError(f"{path}: missing") from e
    except Exception as e:  # PIL raises many kinds on broken files
        raise BopFormatError(f"{path}: unreadable image ({type(e).__name__}: {e})") from e


def _rgb_file(scene_dir: Path, im_id: int) -> Path:
    for ext in (".png", ".jpg", ".jpeg", ".tif"):
        p = scene_dir / "rgb" / f"{im_id:06d}{ext}"
        if p.is_file():
            return p
    raise BopFormatError(f"{scene_dir / 'rgb' / f'{im_id:06d}.png'}: missing (no .png/.jpg/.tif RGB image {im_id})")


def _im_ids(table: Any, path: Path) -> dict[int, Any]:
    if not isinstance(table, dict):
        raise BopFormatError(f"{path}: expected a JSON object keyed by image id, got {type(table).__name__}")
    out = {}
    for k, v in table.items():
        if not (isinstance(k, str) and k.isdigit()):
            raise BopFormatError(f"{path}: key {k!r} is not an image id")
        out[int(k)] = v
    return out


def read_bop_split(
    root: str | os.PathLike,
    split: str,
    *,
    scenes: list[int] | None = None,
    rotation_tol: float = ROTATION_TOL,
    check_models: bool = True,
) -> tuple[list[BopImage], dict[str, list[int]]]:
    """Read and check every image of ``<root>/<split>`` (or of the listed BOP ``scenes``).

    Checks: the split and scene folders exist; ``scene_camera.json`` and ``scene_gt.json`` parse and
    list the same images; each image has ``cam_K`` (a pinhole matrix with last row ``0 0 1``), a
    positive ``depth_scale``, rotations within ``rotation_tol`` of SO(3), its RGB and depth files,
    and RGB and depth of one size; with ``check_models`` every shown object has a mesh in ``models/``.

    Returns:
        ``(images, missing_models)``: the images sorted by ``(scene_id, im_id)``, and
        ``{image name: [obj_id, ...]}`` of images showing objects without a mesh (empty when
        ``check_models`` is False). Raising on those is the caller's choice
        (:class:`BopMissingModelError`).

    Raises:
        BopFormatError: anything above, naming the file and key.
    """
    root = Path(root)
    if not root.is_dir():
        raise BopFormatError(f"{root}: not a directory (BOP dataset root)")
    split_dir = root / split
    if not split_dir.is_dir():
        have = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name != "models")
        raise BopFormatError(f"{split_dir}: no such split folder (folders under {root}: {have})")
    found = sorted(int(p.name) for p in split_dir.iterdir() if p.is_dir() and _SCENE_RE.match(p.name))
    if scenes is not None:
        absent = sorted(set(scenes) - set(found))
        if absent:
            raise BopFormatError(f"{split_dir}: scenes {absent} requested but absent (present: {found})")
        found = sorted(set(scenes))
    if not found:
        raise BopFormatError(f"{split_dir}: no scene folders (names of six or more digits)")
    images: list[BopImage] = []
    missing: dict[str, list[int]] = {}
    model_ok: dict[int, bool] = {}
    for sid in found:
        sdir = split_dir / f"{sid:06d}"
        cam_path, gt_path = sdir / "scene_camera.json", sdir / "scene_gt.json"
        cams = _im_ids(_load_json(cam_path), cam_path)
        gts = _im_ids(_load_json(gt_path), gt_path)
        only = sorted(set(cams) ^ set(gts))
        if only:
            i = only[0]
            holder, other = (cam_path, gt_path) if i in cams else (gt_path, cam_path)
            raise BopFormatError(f"{other}: {i}: missing (image {i} is listed in {holder.name})")
        for im_id in sorted(cams):
            cw = f"{cam_path}: {im_id}"
            cam = cams[im_id]
            K = _numbers(_key(cam, "cam_K", cw), 9, f"{cw}.cam_K").reshape(3, 3)
            if not (np.allclose(K[2], [0, 0, 1]) and K[0, 1] == 0 and K[1, 0] == 0 and K[0, 0] > 0 and K[1, 1] > 0):
                raise BopFormatError(f"{cw}.cam_K: not a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1], got {K.tolist()}")
            scale = _key(cam, "depth_scale", cw)
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
                raise BopFormatError(f"{cw}.depth_scale: expected a positive number (mm per unit), got {scale!r}")
            T_cw = None
            if "cam_R_w2c" in cam or "cam_t_w2c" in cam:
                T_cw = _pose(cam.get("cam_R_w2c"), cam.get("cam_t_w2c"), cw, "cam_R_w2c", "cam_t_w2c", rotation_tol)
            gw = f"{gt_path}: {im_id}"
            entries = gts[im_id]
            if not isinstance(entries, list) or not entries:
                raise BopFormatError(f"{gw}: expected a non-empty list of annotated objects")
            gt = []
            for j, e in enumerate(entries):
                ew = f"{gw}[{j}]"
                oid = _key(e, "obj_id", ew)
                if isinstance(oid, bool) or not isinstance(oid, int) or oid < 0:
                    raise BopFormatError(f"{ew}.obj_id: expected an integer >= 0, got {oid!r}")
                T = _pose(
                    _key(e, "cam_R_m2c", ew), _key(e, "cam_t_m2c", ew), ew, "cam_R_m2c", "cam_t_m2c", rotation_tol
                )
                gt.append(BopGroundTruth(obj_id=oid, T_cam_from_model=T))
            if check_models:
                absent_models = []
                for g in gt:
                    if g.obj_id not in model_ok:
                        model_ok[g.obj_id] = model_path(root, g.obj_id).is_file()
                    if not model_ok[g.obj_id] and g.obj_id not in absent_models:
                        absent_models.append(g.obj_id)
                if absent_models:
                    missing[f"{sid:06d}/{im_id:06d}"] = absent_models
            rgb_path = _rgb_file(sdir, im_id)
            depth_path = sdir / "depth" / f"{im_id:06d}.png"
            w, h, _ = _image_size(rgb_path)
            dw, dh, dmode = _image_size(depth_path)
            if (dw, dh) != (w, h):
                raise BopFormatError(f"{depth_path}: size {dw}x{dh} differs from {rgb_path.name}'s {w}x{h}")
            if dmode not in ("I;16", "I;16B", "I;16L", "I"):
                raise BopFormatError(f"{depth_path}: expected a 16-bit depth PNG, got mode {dmode!r}")
            images.append(BopImage(sid, im_id, rgb_path, depth_path, K, w, h, float(scale), tuple(gt), T_cw))
    return images, missing


def read_rgb(image: BopImage) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB of ``image`` (greyscale / RGBA converted to RGB)."""
    from PIL import Image

    try:
        with Image.open(image.rgb_path) as im:
            rgb = np.asarray(im.convert("RGB"), dtype=np.uint8).copy()
    except Exception as e:  # PIL raises many kinds on broken files
        raise BopFormatError(f"{image.rgb_path}: unreadable image ({type(e).__name__}: {e})") from e
    if rgb.shape[:2] != (image.height, image.width):
        raise BopFormatError(f"{image.rgb_path}: size {rgb.shape[1]}x{rgb.shape[0]} changed since it was listed")
    return rgb


def read_depth_m(image: BopImage) -> np.ndarray:
    """``(H, W)`` float32 capture depth in metres (``value * depth_scale / 1000``; 0 = no return)."""
    from PIL import Image

    try:
        with Image.open(image.depth_path) as im:
            raw = np.asarray(im, dtype=np.float64)
    except Exception as e:  # PIL raises many kinds on broken files
        raise BopFormatError(f"{image.depth_path}: unreadable depth PNG ({type(e).__name__}: {e})") from e
    if raw.shape != (image.height, image.width):
        raise BopFormatError(f"{image.depth_path}: expected shape ({image.height}, {image.width}), got {raw.shape}")
    return (raw * (image.depth_scale / 1000.0)).astype(np.float32)


def load_bop_mesh(root: str | os.PathLike, obj_id: int, model_scale: float) -> trimesh.Trimesh:
    """The mesh of ``obj_id`` scaled to metres (``vertices * model_scale``), in the BOP model frame.

    Raises:
        BopMissingModelError: no such file.  BopFormatError: unreadable, or no triangles.
    """
    path = model_path(root, obj_id)
    if not path.is_file():
        raise BopMissingModelError(f"{path}: missing (object {obj_id})")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds on broken files
        raise BopFormatError(f"{path}: unreadable mesh ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise BopFormatError(f"{path}: holds no triangle mesh")
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, np.float64) * model_scale, faces=mesh.faces, process=True)
    if not np.isfinite(mesh.vertices).all():
        raise BopFormatError(f"{path}: vertices contain NaN or inf")
    return mesh
