"""A torch ``Dataset`` over (scene, view) pairs of the on-disk scene format, with keypoint heatmap
targets and per-keypoint fields of any registered grasp representation.

Heatmap cells (pixel-centre convention, as :meth:`CameraIntrinsics.scaled`): a heatmap of stride
``s`` has ``(H / s, W / s)`` cells; cell ``(i, j)`` (column, row) covers the ``s x s`` pixel block
``[i s, i s + s - 1] x [j s, j s + s - 1]`` and its centre lies at pixel
``(i s + (s - 1) / 2, j s + (s - 1) / 2)``. A pixel ``(u, v)`` therefore has the continuous
cell coordinate ``u_cell = (u + 0.5) / s - 0.5`` (likewise ``v``), and its *nearest cell*
(the one whose block contains it) is ``floor((u + 0.5) / s)``. The sub-cell remainder
``u_cell - floor((u + 0.5) / s)`` lies in ``[-0.5, 0.5)`` and is returned as ``keypoint_offsets``
(CenterNet's offset target). Inverse: ``u = (i + offset + 0.5) s - 0.5``.

Heatmap targets (CenterNet / CornerNet): a Gaussian per keypoint centred *on its nearest cell*,
``exp(-(di^2 + dj^2) / (2 sigma^2))`` with ``di, dj`` in cells, so the target is exactly 1.0 at
that cell; where Gaussians overlap the element-wise maximum is kept. Each Gaussian is cut off
beyond ``ceil(3 sigma)`` cells along either axis (values there are below ``exp(-4.5) = 0.011``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from graspkit.core.errors import ConfigError, GraspkitError, ShapeError
from graspkit.core.representation import Representation
from graspkit.data.format import _scan, load_scene

__all__ = [
    "PER_KEYPOINT_KEYS",
    "STACKED_KEYS",
    "EmptyDatasetError",
    "GraspSceneDataset",
    "collate_grasp_scenes",
    "gaussian_heatmap",
    "pixels_to_cells",
]

DepthSource = Literal["gt", "sensor"]

STACKED_KEYS: tuple[str, ...] = (
    "image",
    "heatmap",
    "normals",
    "normal_valid",
    "depth",
    "instance",
    "K",
    "T_base_from_cam",
)
"""Item keys of fixed shape, stacked to ``(B, ...)`` by :func:`collate_grasp_scenes`."""

PER_KEYPOINT_KEYS: tuple[str, ...] = (
    "keypoints",
    "keypoint_cells",
    "keypoint_offsets",
    "material",
    "object_index",
    "grasp_index",
    "valid",
)
"""Item keys with a leading ``K`` dim (besides ``fields``), padded to ``(B, Kmax, ...)``."""


class EmptyDatasetError(GraspkitError, ValueError):
    """No (scene, view) pair under the root matches the filters."""


def pixels_to_cells(pixels: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest heatmap cells and sub-cell offsets of pixels (see the module docstring).

    Args:
        pixels: ``(K, 2)`` ``(u, v)`` px, pixel-centre convention.
        stride: heatmap stride ``s`` (pixels per cell along each axis).

    Returns:
        ``cells (K, 2)`` int64 ``(column, row) = floor((p + 0.5) / s)`` and
        ``offsets (K, 2)`` float32 ``(p + 0.5) / s - 0.5 - cells`` in ``[-0.5, 0.5)``.

    Example:
        >>> cells, offsets = pixels_to_cells(np.array([[5.0, 9.0]]), 4)
        >>> cells.tolist(), offsets.tolist()
        ([[1, 2]], [[-0.125, -0.125]])
    """
    p = np.asarray(pixels, dtype=np.float64)
    scaled = (p + 0.5) / stride
    cells = np.floor(scaled)
    return cells.astype(np.int64), (scaled - 0.5 - cells).astype(np.float32)


def gaussian_heatmap(cells: np.ndarray, height: int, width: int, sigma: float) -> np.ndarray:
    """CenterNet-style targets: max over keypoints of ``exp(-(di^2 + dj^2) / (2 sigma^2))``.

    Args:
        cells: ``(K, 2)`` integer ``(column, row)`` cells inside the heatmap.
        height, width: heatmap size in cells.
        sigma: Gaussian standard deviation in cells, ``> 0``.

    Returns:
        ``(height, width)`` float32, exactly 1.0 at every keypoint cell, 0 beyond ``ceil(3 sigma)``
        cells (per axis) from every keypoint.

    Raises:
        ShapeError: ``cells`` not ``(K, 2)`` or outside the heatmap.
        ConfigError: ``sigma <= 0``.
    """
    if not sigma > 0:
        raise ConfigError(f"gaussian_heatmap: sigma must be > 0, got {sigma!r}")
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 2:
        raise ShapeError(f"cells: expected shape (K, 2), got {cells.shape}")
    out = np.zeros((height, width), dtype=np.float32)
    if cells.shape[0] == 0:
        return out
    col, row = cells[:, 0].astype(np.int64), cells[:, 1].astype(np.int64)
    outside = (col < 0) | (col >= width) | (row < 0) | (row >= height)
    if outside.any():
        raise ShapeError(
            f"cells: outside the {width}x{height} heatmap at indices {np.flatnonzero(outside)[:10].tolist()}"
        )
    r = math.ceil(3.0 * sigma)
    d = np.arange(-r, r + 1)
    di, dj = np.meshgrid(d, d, indexing="xy")  # di along columns, dj along rows
    g = np.exp(-(di**2 + dj**2) / (2.0 * sigma**2)).astype(np.float32).ravel()
    cols = col[:, None] + di.ravel()[None, :]
    rows = row[:, None] + dj.ravel()[None, :]
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    vals = np.broadcast_to(g, cols.shape)
    np.maximum.at(out, (rows[inside], cols[inside]), vals[inside])
    return out


class GraspSceneDataset(torch.utils.data.Dataset):
    """(scene, view) pairs of a scene-format dataset as dicts of torch tensors.

    Args:
        root: dataset root (folders ``scene_XXXXXX``).
        object_split: ``"familiar"``/``"unfamiliar"`` or None (all).
        style_split: ``"seen"``/``"unseen"`` or None.
        layout: ``"single"``/``"clutter"`` or None.
        representation: a registered representation name or a :class:`Representation` instance;
            its ``encode`` turns each view's keypoint grasps into ``fields``.
        heatmap_stride: pixels per heatmap cell ``s``; must divide the image height and width.
        heatmap_sigma: Gaussian standard deviation in heatmap cells.
        depth_source: ``"gt"`` (rendered depth) or ``"sensor"`` (simulated sensor, 0 = dropout).
        only_valid: drop keypoints whose ``valid`` flag is False (they are counted in ``n_invalid``).
        verify: check file checksums as files are read (see :func:`graspkit.data.format.load_scene`).

    Item (``K`` = number of keypoints kept; ``H, W`` image size; ``s`` the stride):

    ====================  =====================  =======  ===============================================
    key                   shape                  dtype    meaning
    ====================  =====================  =======  ===============================================
    ``image``             ``(3, H, W)``          float32  sRGB / 255 in ``[0, 1]`` (not linearised)
    ``heatmap``           ``(1, H/s, W/s)``      float32  Gaussian keypoint targets (module docstring)
    ``normals``           ``(3, H, W)``          float32  outward unit normals, OpenCV camera frame; 0 invalid
    ``normal_valid``      ``(1, H, W)``          bool     pixels with a normal
    ``depth``             ``(1, H, W)``          float32  m, camera z; 0 = none (``depth_source``)
    ``instance``          ``(H, W)``             int64    -1 nothing, 0 table, ``k`` = object ``k - 1``
    ``keypoints``         ``(K, 2)``             float32  ``(u, v)`` px, pixel-centre convention
    ``keypoint_cells``    ``(K, 2)``             int64    nearest heatmap cell ``(column, row)``
    ``keypoint_offsets``  ``(K, 2)``             float32  sub-cell offset in ``[-0.5, 0.5)`` cells
    ``fields``            name -> ``(K, *shape)`` float32 ``representation.encode(keypoint grasps)``
    ``material``          ``(K,)``               int64    index into ``MATERIAL_CLASSES`` (normal, reflective,
                                                          transparent)
    ``object_index``      ``(K,)``               int64    object of the keypoint's grasp
    ``grasp_index``       ``(K,)``               int64    index into the scene's ``grasps.npz``
    ``valid``             ``(K,)``               bool     the stored flag (all True if ``only_valid``)
    ``K``                 ``(3, 3)``             float64  intrinsic matrix
    ``T_base_from_cam``   ``(4, 4)``             float64  camera pose in the base frame
    ``scene_id``          str                             scene folder name, e.g. ``"scene_000042"``
    ``view``              int                             view index in the scene
    ``n_invalid``         int                             keypoints of the view with ``valid == False``
    ``n_unrepresentable`` int                             valid keypoints whose grasp the representation
                                                          cannot encode (excluded; ``representable_mask``)
    ====================  =====================  =======  ===============================================

    The keypoint grasps are :meth:`View.keypoint_grasps` (camera frame, ``P1`` = the visible
    finger) and the codec context is the view's (intrinsics, ``T_base_from_cam``, platform
    normal, gripper from the manifest), so ``representation.decode(fields, context)`` recovers
    them (in the representation's output frame). A grasp the representation cannot encode raises
    the codec's error (e.g. :class:`UnrepresentableGraspError`) naming the scene and view; nothing
    is dropped silently.

    Raises:
        ConfigError: a bad argument (including a filter value not allowed), or a stride that does
            not divide some scene's image size.
        UnknownComponentError: ``representation`` is not registered.
        EmptyDatasetError: no scene matches.
        SceneFormatError: a scene's manifest is invalid (when listing) or its files are (when loading).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        *,
        object_split: str | None = None,
        style_split: str | None = None,
        layout: str | None = None,
        representation: str | Representation = "monograsp",
        heatmap_stride: int = 4,
        heatmap_sigma: float = 2.0,
        depth_source: DepthSource = "gt",
        only_valid: bool = True,
        verify: bool = True,
    ) -> None:
        if isinstance(heatmap_stride, bool) or not isinstance(heatmap_stride, int) or heatmap_stride < 1:
            raise ConfigError(f"GraspSceneDataset: heatmap_stride must be an int >= 1, got {heatmap_stride!r}")
        if not (isinstance(heatmap_sigma, (int, float)) and math.isfinite(heatmap_sigma) and heatmap_sigma > 0):
            raise ConfigError(f"GraspSceneDataset: heatmap_sigma must be a finite number > 0, got {heatmap_sigma!r}")
        if depth_source not in ("gt", "sensor"):
            raise ConfigError(f"GraspSceneDataset: depth_source must be 'gt' or 'sensor', got {depth_source!r}")
        if isinstance(representation, str):
            from graspkit import get_representation

            representation = get_representation(representation)
        self.root = Path(root)
        self.representation: Representation = representation
        self.heatmap_stride = heatmap_stride
        self.heatmap_sigma = float(heatmap_sigma)
        self.depth_source = depth_source
        self.only_valid = bool(only_valid)
        self.verify = bool(verify)
        self.filters = {"object_split": object_split, "style_split": style_split, "layout": layout}

        index: list[tuple[Path, int]] = []
        for path, manifest in _scan(self.root, **self.filters, need_manifest=True):
            assert manifest is not None
            H, W = manifest.intrinsics.height, manifest.intrinsics.width
            if H % heatmap_stride or W % heatmap_stride:
                raise ConfigError(
                    f"GraspSceneDataset: heatmap_stride {heatmap_stride} does not divide the {W}x{H} images of "
                    f"{path.name}"
                )
            index.extend((path, v) for v in range(len(manifest.views)))
        if not index:
            shown = {k: v for k, v in self.filters.items() if v is not None}
            raise EmptyDatasetError(f"GraspSceneDataset: no scene under {self.root} matches {shown or 'any filter'}")
        self._index = index

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return (
            f"GraspSceneDataset({self.root}, {len(self)} views, representation={self.representation.name!r}, "
            f"stride={self.heatmap_stride}, sigma={self.heatmap_sigma}, depth={self.depth_source!r})"
        )

    def locate(self, index: int) -> tuple[Path, int]:
        """``(scene folder, view index)`` of item ``index``."""
        return self._index[index]

    def __getitem__(self, index: int) -> dict[str, Any]:
        path, v = self._index[index]
        view = load_scene(path, verify=self.verify).view(v)
        kp = view.keypoints
        keep = kp.valid.copy() if self.only_valid else np.ones(len(kp), dtype=bool)
        n_invalid = int((~kp.valid).sum())
        all_grasps = view.keypoint_grasps()
        # grasps the representation cannot express (e.g. an upward approach for MonoGraspNet, whose
        # decoder always points n_z at the platform) are excluded from this representation's
        # targets -- and counted, never dropped silently
        mask_fn = getattr(self.representation, "representable_mask", None)
        representable = (
            np.asarray(mask_fn(all_grasps, view.codec_context()), dtype=bool) if mask_fn and len(kp) else keep | True
        )
        n_unrepresentable = int((keep & ~representable).sum())
        keep &= representable
        pixels = kp.pixels[keep]
        grasps = all_grasps.subset(np.flatnonzero(keep))
        fields = self._encode(grasps, view, path.name)

        H, W = view.depth.shape
        s = self.heatmap_stride
        cells, offsets = pixels_to_cells(pixels, s)
        heatmap = gaussian_heatmap(cells, H // s, W // s, self.heatmap_sigma)
        depth = view.depth if self.depth_source == "gt" else view.sensor_depth
        image = np.ascontiguousarray(view.rgb.transpose(2, 0, 1))
        return {
            "image": torch.from_numpy(image).to(torch.float32).div_(255.0),
            "heatmap": torch.from_numpy(heatmap)[None],
            "normals": torch.from_numpy(np.ascontiguousarray(view.normals.transpose(2, 0, 1))),
            "normal_valid": torch.from_numpy(view.normal_valid)[None],
            "depth": torch.from_numpy(np.ascontiguousarray(depth))[None],
            "instance": torch.from_numpy(view.instance.astype(np.int64)),
            "keypoints": torch.from_numpy(np.ascontiguousarray(pixels)),
            "keypoint_cells": torch.from_numpy(cells),
            "keypoint_offsets": torch.from_numpy(offsets),
            "fields": fields,
            "material": torch.from_numpy(view.material_index[keep]),
            "object_index": torch.from_numpy(view.object_index[keep]),
            "grasp_index": torch.from_numpy(kp.grasp_index[keep]),
            "valid": torch.from_numpy(kp.valid[keep]),
            "K": torch.from_numpy(view.intrinsics.K),
            "T_base_from_cam": torch.from_numpy(view.T_base_from_cam.copy()),
            "scene_id": path.name,
            "view": v,
            "n_invalid": n_invalid,
            "n_unrepresentable": n_unrepresentable,
        }

    def _encode(self, grasps: Any, view: Any, scene_name: str) -> dict[str, torch.Tensor]:
        rep = self.representation
        if len(grasps) == 0:
            return {f.name: torch.zeros((0, *f.shape), dtype=torch.float32) for f in rep.fields}
        try:
            encoded = rep.encode(grasps, view.codec_context())
        except GraspkitError as e:
            try:
                err = type(e)(f"{scene_name} view {view.index}: {e}")
            except Exception:  # an error type with a special constructor: keep it as it is
                raise e from None
            raise err from e
        return {k: torch.as_tensor(np.asarray(a), dtype=torch.float32) for k, a in encoded.items()}


def _pad(tensors: Sequence[torch.Tensor], k_max: int, key: str) -> torch.Tensor:
    first = tensors[0]
    tails = {tuple(t.shape[1:]) for t in tensors}
    if len(tails) != 1:
        raise ShapeError(f"collate_grasp_scenes: {key}: per-keypoint shapes differ across the batch {sorted(tails)}")
    out = torch.zeros((len(tensors), k_max, *first.shape[1:]), dtype=first.dtype)
    for b, t in enumerate(tensors):  # one copy per item, not per keypoint
        out[b, : t.shape[0]] = t
    return out


def collate_grasp_scenes(batch: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Collate :class:`GraspSceneDataset` items: stack fixed-size tensors, pad per-keypoint ones.

    Per-keypoint tensors (:data:`PER_KEYPOINT_KEYS` and every ``fields`` entry) are padded with
    zeros to ``Kmax``, the largest ``K`` of the batch; nothing is truncated. ``keypoint_mask``
    ``(B, Kmax)`` bool is True at real keypoints (the first ``K_b`` of row ``b``).

    Returns:
        ``(B, ...)`` tensors for :data:`STACKED_KEYS`; ``(B, Kmax, ...)`` for the per-keypoint ones
        and ``fields``; ``keypoint_mask (B, Kmax)`` bool; ``num_keypoints (B,)``, ``view (B,)`` and
        ``n_invalid (B,)`` int64; ``scene_id`` a list of str.

    Raises:
        ShapeError: an empty batch, images of different sizes, or items with different field names.
    """
    if not batch:
        raise ShapeError("collate_grasp_scenes: empty batch")
    out: dict[str, Any] = {}
    for key in STACKED_KEYS:
        shapes = {tuple(item[key].shape) for item in batch}
        if len(shapes) != 1:
            raise ShapeError(f"collate_grasp_scenes: {key}: shapes differ across the batch {sorted(shapes)}")
        out[key] = torch.stack([item[key] for item in batch])
    counts = [int(item["keypoints"].shape[0]) for item in batch]
    k_max = max(counts)
    for key in PER_KEYPOINT_KEYS:
        out[key] = _pad([item[key] for item in batch], k_max, key)
    names = {tuple(sorted(item["fields"])) for item in batch}
    if len(names) != 1:
        raise ShapeError(f"collate_grasp_scenes: fields: items have different field names {sorted(names)}")
    out["fields"] = {name: _pad([item["fields"][name] for item in batch], k_max, name) for name in batch[0]["fields"]}
    num = torch.tensor(counts, dtype=torch.int64)
    out["num_keypoints"] = num
    out["keypoint_mask"] = torch.arange(k_max)[None, :] < num[:, None]
    out["scene_id"] = [item["scene_id"] for item in batch]
    out["view"] = torch.tensor([item["view"] for item in batch], dtype=torch.int64)
    out["n_invalid"] = torch.tensor([item["n_invalid"] for item in batch], dtype=torch.int64)
    out["n_unrepresentable"] = torch.tensor([item.get("n_unrepresentable", 0) for item in batch], dtype=torch.int64)
    return out
