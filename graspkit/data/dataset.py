"""A torch ``Dataset`` over (scene, view) pairs of the on-disk scene format, with keypoint heatmap
targets and per-keypoint fields of any registered grasp representation.

Heatmap cells and targets follow :mod:`graspkit.data.heatmaps`, the convention the detector
(:class:`graspkit.components.detectors.HeatmapDetector`) predicts and is trained with: cell
``(i, j)`` = ``(row, column)`` of a stride-``s`` heatmap is centred on pixel ``(j s, i s)``, a
pixel ``(u, v)`` has cell coordinates ``(u / s, v / s)`` and its nearest cell is
``floor(u / s + 0.5)``; the item's ``heatmap`` is exactly
:func:`~graspkit.data.heatmaps.render_heatmap_targets` of its keypoints (CenterNet Gaussians of
window radius ``heatmap_radius``, peak 1 at each nearest cell).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from graspkit.core.errors import ConfigError, GraspkitError, ShapeError
from graspkit.core.representation import Representation
from graspkit.data.format import load_scene
from graspkit.data.format.paths import _scan
from graspkit.data.heatmaps import DEFAULT_RADIUS, heatmap_shape, nearest_cells, render_heatmap_targets

__all__ = [
    "PER_KEYPOINT_KEYS",
    "STACKED_KEYS",
    "EmptyDatasetError",
    "GraspSceneDataset",
    "collate_grasp_scenes",
    "move_to_device",
]

DepthSource = Literal["gt", "sensor"]
LabelChoice = Literal["verified", "collision_free"]
ApproachSide = Literal["any", "rightward"]

VERTICAL_TOLERANCE_DEG = 10.0
"""Approaches within this angle of the platform's downward normal have no side (kept by
``approach_side="rightward"``)."""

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


class GraspSceneDataset(torch.utils.data.Dataset):
    """(scene, view) pairs of a scene-format dataset as dicts of torch tensors.

    Args:
        root: dataset root (folders ``scene_XXXXXX``), or a sequence of roots read as one dataset in
            that order (a scene id may recur across roots: items are told apart by ``scene_dir``;
            a root given twice is a ConfigError). :attr:`root` is the first, :attr:`roots` all.
        object_split: ``"familiar"``/``"unfamiliar"``/``"procedural"`` or None (all).
        style_split: ``"seen"``/``"unseen"`` or None.
        layout: ``"single"``/``"clutter"`` or None.
        representation: a registered representation name or a :class:`Representation` instance;
            its ``encode`` turns each view's keypoint grasps into ``fields``.
        heatmap_stride: heatmap output stride ``s`` (pixels per cell); must divide the image height
            and width (the heatmap is then ``(H / s, W / s)``, :func:`~graspkit.data.heatmaps.heatmap_shape`).
        heatmap_radius: Gaussian window radius ``r`` in cells (``sigma = (2 r + 1) / 6``), as
            :func:`~graspkit.data.heatmaps.render_heatmap_targets`; the default is the detector's.
        depth_source: ``"gt"`` (rendered depth) or ``"sensor"`` (simulated sensor, 0 = dropout).
        only_valid: drop keypoints whose ``valid`` flag is False (they are counted in ``n_invalid``).
        verify: check file checksums as files are read (see :func:`graspkit.data.format.load_scene`).
        one_grasp_per_pixel: keep one labelled grasp per keypoint pixel -- the one approaching the
            platform most directly. The labeller samples several approach rotations about each
            contact axis, so one contact pixel carries grasps that differ only in the angle; a
            per-keypoint regressor (the DWA head) would learn their mean angle. Dropped duplicates
            are counted in ``n_duplicates``.
        labels: which labelled grasps are targets. ``"verified"`` (default): keypoints whose grasp
            was executed in physics and failed (``grasps.npz`` ``trial_outcome > 0``) are dropped and
            counted in ``n_physics_failed``; keypoints of grasps never executed (format-version-1
            scenes, or scenes generated with ``grasps.verify=false``) are kept, counted in
            ``n_not_executed``, and a warning at construction names how many such scenes there are.
            ``"collision_free"``: every stored keypoint, as before physics-verified labels.
        approach_side: ``"any"`` (default): every label is a target. ``"rightward"``: of the
            approaches tilted away from the platform's downward normal by more than
            :data:`VERTICAL_TOLERANCE_DEG`, keep those whose horizontal component points to the
            camera's right (``t . r >= 0``, ``t`` the approach's component in the platform plane,
            ``r`` the camera's x axis projected onto it; :func:`rightward_approach_mask`). The
            labeller's approaches about a contact axis come in mirror pairs, ``phi`` and
            ``pi - phi`` (the hand tilted to either side of the vertical plane through ``n_x``), so
            a regressor of ``phi`` trained on both learns their mean, ``pi / 2``: a top-down approach
            that neither label is (measured: half the stride-8 cells of the training scenes hold
            targets on both sides). Keeping one side by a rule the image shows makes the target a
            function of the image. Dropped keypoints are counted in ``n_other_side``. Measured on
            the bundled recipe: no change in the trials. The rule is perpendicular to the pairs of
            the commonest contacts: on an object's silhouette ``n_x`` is along the image rows, so
            the pair tilts towards and away from the camera and ``t . r ~ 0`` keeps an arbitrary
            member. The head's ``mirror_angles`` loss option with the pipeline's
            ``approach_side="camera"`` replaces it (README, "The angle").
        depth_margin: m, ``>= 0``; ``0`` (default) keeps every label. Else only keypoints whose
            *executed* grasp tolerates a contact found up to ``depth_margin`` too far from the
            camera are targets: the open hand (fully open, as the trial opens it) pushed
            ``depth_margin / 2`` and ``depth_margin`` deeper along its approach must stay clear of
            the scene's objects and above the table plane
            (:func:`graspkit.data.labels.depth_margin_mask`). The executed grasp is, with
            ``margin_member="camera"`` (default), the member of the label's mirror pair
            (:func:`graspkit.data.labels.mirror_grasps`) whose approach is closer to the view's
            optical axis (ties: the label), the grasp a pipeline with ``approach_side="camera"``
            executes; with ``"label"`` the label itself. The check runs once per scene for every
            label and its mirror (cached). Dropped keypoints are counted in ``n_shallow_margin``.
            Measured (README, "Labels with room behind the contacts"): with every field from ground
            truth, a contact 1 cm too deep succeeds on 44.6 % of the labels as they are and on 73.8 %
            with a 1 cm margin; a detector trained on such labels did not move the learned pipeline.
        margin_member: ``"camera"`` or ``"label"`` (``depth_margin``).

    Item (``K`` = number of keypoints kept; ``H, W`` image size; ``s`` the stride):

    ====================  =====================  =======  ===============================================
    key                   shape                  dtype    meaning
    ====================  =====================  =======  ===============================================
    ``image``             ``(3, H, W)``          float32  sRGB / 255 in ``[0, 1]`` (not linearised)
    ``heatmap``           ``(1, H/s, W/s)``      float32  ``render_heatmap_targets`` of the keypoints
    ``normals``           ``(3, H, W)``          float32  outward unit normals, OpenCV camera frame; 0 invalid
    ``normal_valid``      ``(1, H, W)``          bool     pixels with a normal
    ``depth``             ``(1, H, W)``          float32  m, camera z; 0 = none (``depth_source``)
    ``instance``          ``(H, W)``             int64    -1 nothing, 0 table, ``k`` = object ``k - 1``
    ``keypoints``         ``(K, 2)``             float32  ``(u, v)`` px, pixel-centre convention
    ``keypoint_cells``    ``(K, 2)``             int64    nearest heatmap cell ``(column, row)`` (peak 1)
    ``keypoint_offsets``  ``(K, 2)``             float32  ``keypoints / s - keypoint_cells`` (cells; see
                                                          :func:`~graspkit.data.heatmaps.nearest_cells`)
    ``fields``            name -> ``(K, *shape)`` float32 ``representation.encode(keypoint grasps)``
    ``material``          ``(K,)``               int64    index into ``MATERIAL_CLASSES`` (normal, reflective,
                                                          transparent)
    ``object_index``      ``(K,)``               int64    object of the keypoint's grasp
    ``grasp_index``       ``(K,)``               int64    index into the scene's ``grasps.npz``
    ``valid``             ``(K,)``               bool     the stored flag (all True if ``only_valid``)
    ``K``                 ``(3, 3)``             float64  intrinsic matrix
    ``T_base_from_cam``   ``(4, 4)``             float64  camera pose in the base frame
    ``scene_id``          str                             scene folder name, e.g. ``"scene_000042"``
    ``scene_dir``         str                             the scene folder's path (unique across roots)
    ``view``              int                             view index in the scene
    ``n_invalid``         int                             keypoints of the view with ``valid == False``
    ``n_unrepresentable`` int                             valid keypoints whose grasp the representation
                                                          cannot encode (excluded; ``representable_mask``)
    ``n_duplicates``      int                             keypoints sharing a pixel with a more top-down
                                                          grasp (excluded; ``one_grasp_per_pixel``)
    ``n_physics_failed``  int                             kept-so-far keypoints whose grasp failed in
                                                          physics (excluded with ``labels="verified"``)
    ``n_not_executed``    int                             kept-so-far keypoints whose grasp was never
                                                          executed (``trial_outcome = -1``)
    ``n_shallow_margin``  int                             kept-so-far keypoints whose executed grasp has
                                                          less than ``depth_margin`` room (excluded)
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
        root: str | os.PathLike | Sequence[str | os.PathLike],
        *,
        object_split: str | None = None,
        style_split: str | None = None,
        layout: str | None = None,
        representation: str | Representation = "monograsp",
        heatmap_stride: int = 4,
        heatmap_radius: int = DEFAULT_RADIUS,
        depth_source: DepthSource = "gt",
        only_valid: bool = True,
        verify: bool = True,
        one_grasp_per_pixel: bool = True,
        labels: LabelChoice = "verified",
        approach_side: ApproachSide = "any",
        depth_margin: float = 0.0,
        margin_member: Literal["camera", "label"] = "camera",
    ) -> None:
        if isinstance(heatmap_stride, bool) or not isinstance(heatmap_stride, int) or heatmap_stride < 1:
            raise ConfigError(f"GraspSceneDataset: heatmap_stride must be an int >= 1, got {heatmap_stride!r}")
        if isinstance(heatmap_radius, bool) or not isinstance(heatmap_radius, int) or heatmap_radius < 0:
            raise ConfigError(f"GraspSceneDataset: heatmap_radius must be an int >= 0, got {heatmap_radius!r}")
        if labels not in ("verified", "collision_free"):
            raise ConfigError(f"GraspSceneDataset: labels must be 'verified' or 'collision_free', got {labels!r}")
        if approach_side not in ("any", "rightward"):
            raise ConfigError(f"GraspSceneDataset: approach_side must be 'any' or 'rightward', got {approach_side!r}")
        if (
            isinstance(depth_margin, bool)
            or not isinstance(depth_margin, (int, float))
            or not (np.isfinite(depth_margin) and depth_margin >= 0)
        ):
            raise ConfigError(f"GraspSceneDataset: depth_margin must be a finite number >= 0 (m), got {depth_margin!r}")
        if margin_member not in ("camera", "label"):
            raise ConfigError(f"GraspSceneDataset: margin_member must be 'camera' or 'label', got {margin_member!r}")
        if depth_source not in ("gt", "sensor"):
            raise ConfigError(f"GraspSceneDataset: depth_source must be 'gt' or 'sensor', got {depth_source!r}")
        if isinstance(representation, str):
            from graspkit import get_representation

            representation = get_representation(representation)
        roots = [root] if isinstance(root, (str, os.PathLike)) else list(root)
        if not roots:
            raise ConfigError("GraspSceneDataset: root: no dataset root given")
        self.roots: tuple[Path, ...] = tuple(Path(r) for r in roots)
        resolved = [r.resolve() for r in self.roots]
        twice = sorted({str(r) for r in resolved if resolved.count(r) > 1})
        if twice:
            raise ConfigError(f"GraspSceneDataset: root: {twice} given more than once")
        self.root = self.roots[0]
        self.representation: Representation = representation
        self.heatmap_stride = heatmap_stride
        self.heatmap_radius = heatmap_radius
        self.depth_source = depth_source
        self.only_valid = bool(only_valid)
        self.verify = bool(verify)
        self.one_grasp_per_pixel = bool(one_grasp_per_pixel)
        self.labels = labels
        self.approach_side = approach_side
        self.depth_margin = float(depth_margin)
        self.margin_member = margin_member
        self._margins: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.filters = {"object_split": object_split, "style_split": style_split, "layout": layout}

        index: list[tuple[Path, int]] = []
        unverified = 0
        scanned = (item for r in self.roots for item in _scan(r, **self.filters, need_manifest=True))
        for path, manifest in scanned:
            assert manifest is not None
            unverified += not _physics_verified(manifest)
            H, W = manifest.intrinsics.height, manifest.intrinsics.width
            if H % heatmap_stride or W % heatmap_stride:
                raise ConfigError(
                    f"GraspSceneDataset: heatmap_stride {heatmap_stride} does not divide the {W}x{H} images of "
                    f"{path.name}"
                )
            index.extend((path, v) for v in range(len(manifest.views)))
        if not index:
            shown = {k: v for k, v in self.filters.items() if v is not None}
            where = self.root if len(self.roots) == 1 else [str(r) for r in self.roots]
            raise EmptyDatasetError(f"GraspSceneDataset: no scene under {where} matches {shown or 'any filter'}")
        self._index = index
        if labels == "verified" and unverified:
            warnings.warn(
                f"GraspSceneDataset({self.root}): {unverified} scene(s) have no physics-verified labels (format "
                "version 1, or generated with grasps.verify=false); their collision-free labels are used "
                "unverified (counted per item in n_not_executed). Regenerate them to train on verified grasps.",
                stacklevel=2,
            )

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return (
            f"GraspSceneDataset({self.root}, {len(self)} views, representation={self.representation.name!r}, "
            f"stride={self.heatmap_stride}, radius={self.heatmap_radius}, depth={self.depth_source!r})"
        )

    def locate(self, index: int) -> tuple[Path, int]:
        """``(scene folder, view index)`` of item ``index``."""
        return self._index[index]

    def __getitem__(self, index: int) -> dict[str, Any]:
        path, v = self._index[index]
        scene = load_scene(path, verify=self.verify)
        view = scene.view(v)
        kp = view.keypoints
        keep = kp.valid.copy() if self.only_valid else np.ones(len(kp), dtype=bool)
        n_invalid = int((~kp.valid).sum())
        outcome = np.asarray(scene.grasp_labels().trial_outcome)[kp.grasp_index]
        n_not_executed = int((keep & (outcome < 0)).sum())
        n_physics_failed = 0
        if self.labels == "verified":
            failed = outcome > 0
            n_physics_failed = int((keep & failed).sum())
            keep &= ~failed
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
        n_other_side = 0
        if self.approach_side == "rightward" and keep.any():
            side = rightward_approach_mask(all_grasps, view.codec_context())
            n_other_side = int((keep & ~side).sum())
            keep &= side
        n_shallow_margin = 0
        if self.depth_margin > 0 and keep.any():
            roomy = self._roomy(path, scene, kp.grasp_index, view.T_base_from_cam)
            n_shallow_margin = int((keep & ~roomy).sum())
            keep &= roomy
        n_duplicates = 0
        if self.one_grasp_per_pixel and keep.any():
            unique = _most_top_down_per_pixel(kp.pixels, all_grasps, view.codec_context(), keep)
            n_duplicates = int((keep & ~unique).sum())
            keep &= unique
        pixels = kp.pixels[keep]
        grasps = all_grasps.subset(np.flatnonzero(keep))
        fields = self._encode(grasps, view, path.name)

        H, W = view.depth.shape
        s = self.heatmap_stride
        kp_px = torch.from_numpy(np.ascontiguousarray(pixels, dtype=np.float32))
        cells, offsets = nearest_cells(kp_px, s, heatmap_shape((H, W), s))
        heatmap = render_heatmap_targets(
            kp_px[None], torch.ones((1, len(kp_px)), dtype=torch.bool), (H, W), s, radius=self.heatmap_radius
        )[0]
        depth = view.depth if self.depth_source == "gt" else view.sensor_depth
        image = np.ascontiguousarray(view.rgb.transpose(2, 0, 1))
        return {
            "image": torch.from_numpy(image).to(torch.float32).div_(255.0),
            "heatmap": heatmap,
            "normals": torch.from_numpy(np.ascontiguousarray(view.normals.transpose(2, 0, 1))),
            "normal_valid": torch.from_numpy(view.normal_valid)[None],
            "depth": torch.from_numpy(np.ascontiguousarray(depth))[None],
            "instance": torch.from_numpy(view.instance.astype(np.int64)),
            "keypoints": kp_px,
            "keypoint_cells": cells,
            "keypoint_offsets": offsets,
            "fields": fields,
            "material": torch.from_numpy(view.material_index[keep]),
            "object_index": torch.from_numpy(view.object_index[keep]),
            "grasp_index": torch.from_numpy(kp.grasp_index[keep]),
            "valid": torch.from_numpy(kp.valid[keep]),
            "K": torch.from_numpy(view.intrinsics.K),
            "T_base_from_cam": torch.from_numpy(view.T_base_from_cam.copy()),
            "scene_id": path.name,
            "scene_dir": str(path),
            "view": v,
            "n_invalid": n_invalid,
            "n_unrepresentable": n_unrepresentable,
            "n_duplicates": n_duplicates,
            "n_other_side": n_other_side,
            "n_physics_failed": n_physics_failed,
            "n_not_executed": n_not_executed,
            "n_shallow_margin": n_shallow_margin,
        }

    def _roomy(self, path: Path, scene: Any, grasp_index: np.ndarray, T_base_from_cam: np.ndarray) -> np.ndarray:
        """``(K,)`` bool: the keypoints (their scene grasps ``grasp_index``) whose executed grasp has
        ``depth_margin`` of room (class docstring); the per-scene check is cached."""
        from graspkit.data.labels import depth_margin_mask, mirror_grasps

        key = str(path)
        if key not in self._margins:
            m = scene.manifest
            grasps = scene.grasps()
            up = np.asarray(m.platform_normal, dtype=np.float64)
            mirrored = mirror_grasps(grasps, up)
            obstacles = [(o.mesh, o.T_world_from_obj) for o in scene.objects]
            ok = [depth_margin_mask(g, obstacles, m.gripper, self.depth_margin, up=up) for g in (grasps, mirrored)]
            approach = [np.asarray(g.approach, dtype=np.float64) for g in (grasps, mirrored)]
            self._margins[key] = (ok[0], ok[1], approach[0], approach[1])
        ok_self, ok_mirror, a_self, a_mirror = self._margins[key]
        if self.margin_member == "label":
            return ok_self[grasp_index]
        axis = np.asarray(T_base_from_cam, dtype=np.float64)[:3, 2]  # the optical axis, base frame
        use_mirror = a_mirror[grasp_index] @ axis > a_self[grasp_index] @ axis
        return np.where(use_mirror, ok_mirror[grasp_index], ok_self[grasp_index])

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


def _physics_verified(manifest: Any) -> bool:
    """Whether a scene's grasps were executed in physics: format version >= 2 and not generated
    with ``grasps.verify = false``."""
    if manifest.format_version < 2:
        return False
    grasps = manifest.generator.config.get("config", {}).get("grasps", {})
    return bool(grasps.get("verify", True)) if isinstance(grasps, Mapping) else True


def rightward_approach_mask(
    grasps: Any, ctx: Any, vertical_tolerance_deg: float = VERTICAL_TOLERANCE_DEG
) -> np.ndarray:
    """``(N,)`` bool: the grasps kept by ``approach_side="rightward"`` (:class:`GraspSceneDataset`).

    With ``n`` the platform normal (base frame), ``a`` a grasp's unit approach in the base frame and
    ``t = a - (a . n) n`` its component in the platform plane, a grasp is kept when ``|t| <=
    sin(vertical_tolerance_deg)`` (a near-vertical approach has no side) or ``t . r >= 0``, where ``r``
    is the camera's x axis (image right, ``T_base_from_cam[:3, 0]``) projected onto the platform
    plane. Mirror pairs ``t`` / ``-t`` (``phi`` / ``pi - phi`` about one closing axis) keep exactly one
    member unless ``t`` is perpendicular to ``r`` (closing along the image's rows). A camera whose x
    axis is along ``n`` (no horizontal image direction) keeps everything.

    Args:
        grasps: a :class:`~graspkit.core.grasps.GraspSet` (any frame the context transforms).
        ctx: its :class:`~graspkit.core.representation.CodecContext` (``T_base_from_cam``, platform normal).
    """
    n = np.asarray(ctx.platform_normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    a = np.asarray(grasps.transformed(ctx.T_base_from_cam, "base").approach, dtype=np.float64)
    t = a - (a @ n)[:, None] * n
    r = np.asarray(ctx.T_base_from_cam, dtype=np.float64)[:3, 0]
    r = r - (r @ n) * n
    if np.linalg.norm(r) < 1e-6:
        return np.ones(len(a), dtype=bool)
    vertical = np.linalg.norm(t, axis=-1) <= np.sin(np.deg2rad(vertical_tolerance_deg))
    return vertical | (t @ r >= 0.0)


def _most_top_down_per_pixel(pixels: np.ndarray, grasps: Any, ctx: Any, keep: np.ndarray) -> np.ndarray:
    """``(K,)`` bool: among the kept keypoints sharing one pixel (labelled grasps differ only by
    their approach rotation about the contact axis), the one whose approach points most directly
    at the platform (smallest ``approach . n`` in the base frame); ties keep the first."""
    H_W = np.rint(pixels).astype(np.int64)
    pix = H_W[:, 1] * (int(H_W[:, 0].max(initial=0)) + 1) + H_W[:, 0]
    approach = grasps.transformed(ctx.T_base_from_cam, "base").approach
    down = np.asarray(approach) @ np.asarray(ctx.platform_normal)
    idx = np.flatnonzero(keep)
    order = idx[np.lexsort((idx, down[idx], pix[idx]))]
    first = np.ones(order.size, dtype=bool)
    first[1:] = pix[order[1:]] != pix[order[:-1]]
    out = np.zeros(keep.shape, dtype=bool)
    out[order[first]] = True
    return out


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
        ``n_invalid (B,)`` int64; ``scene_id`` and ``scene_dir`` lists of str.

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
    out["scene_dir"] = [item.get("scene_dir") for item in batch]
    out["view"] = torch.tensor([item["view"] for item in batch], dtype=torch.int64)
    out["n_invalid"] = torch.tensor([item["n_invalid"] for item in batch], dtype=torch.int64)
    out["n_unrepresentable"] = torch.tensor([item.get("n_unrepresentable", 0) for item in batch], dtype=torch.int64)
    out["n_duplicates"] = torch.tensor([item.get("n_duplicates", 0) for item in batch], dtype=torch.int64)
    return out


def move_to_device(batch: Mapping[str, Any], device: torch.device) -> dict[str, Any]:
    """Tensors of a collated batch (one level of nested dicts, e.g. ``fields``) moved to ``device``."""
    out: dict[str, Any] = {}
    for k, v in batch.items():
        if isinstance(v, torch.Tensor):
            out[k] = v.to(device, non_blocking=True)
        elif isinstance(v, Mapping):
            out[k] = {
                kk: vv.to(device, non_blocking=True) if isinstance(vv, torch.Tensor) else vv for kk, vv in v.items()
            }
        else:
            out[k] = v
    return out
